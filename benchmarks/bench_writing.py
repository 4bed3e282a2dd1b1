"""The writing step of ``f16-gcs simulate`` on a 300 s flight, in CPU time: the CSV and the
JSON, and the compiled ``repr`` per number.

    .venv/bin/python benchmarks/bench_writing.py [--repeats 5]

One process flies ``benchmarks/scenarios/long-300s.yaml`` in-process (the ahead-of-time
build when it is current, ``make aot``; a line says which), then times, in CPU seconds
(``time.process_time``: a loaded machine stretches the wall time much more), each repeat
into a fresh directory: :func:`gcs_tools.flight.simulate.write_outputs` without figures
(``timeseries.csv`` and ``metrics.json``, as ``simulate --no-figures`` writes them), the
CSV formatter alone into memory (:func:`gcs_tools.flight.float_text.write_csv_rows`, per
number), the metrics' JSON alone, and, once, the same CSV with ``csv.writer`` and ``repr``
(the bytes are checked equal). Prints the minimum and the median of the repeats.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
SCENARIO = HERE / "scenarios" / "long-300s.yaml"


def cpu_s(f: Callable[[], object], repeats: int) -> list[float]:
    """CPU seconds of each of ``repeats`` calls of ``f``."""
    out = []
    for _ in range(repeats):
        c0 = time.process_time()
        f()
        out.append(time.process_time() - c0)
    return out


def python_csv(columns: list[Any], text_col: int, texts: list[str]) -> bytes:
    """The same rows with ``csv.writer`` and ``repr`` (the reference)."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\n")
    lists = [c.tolist() for c in columns]
    for k, text in enumerate(texts):
        row = [repr(v[k]) for v in lists]
        row.insert(text_col, text)
        w.writerow(row)
    return buf.getvalue().encode()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    sys.path.insert(0, str(HERE.parent))
    from gcs_tools.flight import simulate as sim
    from gcs_tools.flight.aot import loader
    from gcs_tools.flight.float_text import write_csv_rows
    from gcs_tools.flight.scenario import load_scenario

    result = sim.simulate(load_scenario(SCENARIO))
    header = sim.COLUMNS + (sim.DISTURBED_COLUMNS if result.scenario.disturbed else ())
    columns = [result.columns[c] for c in header if c != "mode"]
    text_col = header.index("mode")
    numbers = len(columns) * result.rows
    print(f"{result.rows} rows x {len(columns)} numbers; ahead-of-time build: "
          f"{loader.status()}")
    with tempfile.TemporaryDirectory() as tmp:
        dirs = iter(range(args.repeats))
        outputs = cpu_s(lambda: sim.write_outputs(result, Path(tmp) / str(next(dirs)),
                                                  figures=False), args.repeats)
        text = (Path(tmp) / "0" / "timeseries.csv").read_bytes()
    formatter = cpu_s(lambda: write_csv_rows(io.BytesIO(), columns, text_col, result.modes),
                      args.repeats)
    metrics = cpu_s(lambda: json.dumps(sim._json_clean(result.metrics), indent=2,
                                       allow_nan=False), args.repeats)
    c0 = time.process_time()
    reference = python_csv(columns, text_col, result.modes)
    python_s = time.process_time() - c0
    same = text == (",".join(header) + "\n").encode() + reference
    for name, ts in (("write_outputs (CSV + JSON, no figures)", outputs),
                     ("CSV formatter alone, into memory", formatter),
                     ("metrics JSON alone", metrics)):
        print(f"{name:40s}: {min(ts) * 1e3:6.1f} ms CPU (median {statistics.median(ts) * 1e3:.1f})")
    print(f"{'per number (formatter)':40s}: {min(formatter) / numbers * 1e9:6.1f} ns")
    print(f"{'csv.writer with repr (once)':40s}: {python_s * 1e3:6.0f} ms CPU, "
          f"{python_s / min(formatter):.0f}x the formatter; same bytes: {same}")


if __name__ == "__main__":
    main()
