"""``f16-gcs run MISSION.yaml`` without ``--launch``: fly a scenario on whatever autopilot is
listening, as a ground station (:class:`gcs_tools.link.client.GcsClient`).

Time. Everything is simulation time from the telemetry (ATTITUDE ``time_boot_ms``), never
the wall clock: the run starts at the first telemetry sample (``t0``, the autopilot may have
been flying for a while); an ``at_s`` entry is sent when a sample with ``time >= t0 + at_s``
arrives, an ``after_s`` entry ``after_s`` after the previous entry (a command's due time, or
the sample time at which a wait was met); a wait's ``timeout_s`` and the run's
``duration_s`` are simulation seconds. So a command lands within one telemetry period of its
time (not at an exact control step: that is what ``--launch`` and its plant hold are for)
and the script behaves the same at any plant speed. The only wall-clock limits are for a
dead link: the connection timeout and ``stall_s`` without a new telemetry sample.

Commands. One entry becomes the commands of :mod:`gcs_tools.flight.commands` (the mapping
the offline loop and ``--launch`` use: mode first, then the attitude or load-factor targets,
altitude, airspeed, heading; an altitude without ``climb_rate_mps`` as
``DO_CHANGE_ALTITUDE``), each awaiting its COMMAND_ACK; a refusal stops the run with the
MAV_RESULT and the STATUSTEXT reason. ``alpha_delta_deg`` is relative to the angle of attack at
``t0`` (live, the trim alpha is not known; the aircraft is assumed trimmed at the start).

Recording. The client's datagrams (both directions) are tapped before its decoder
(:class:`gcs_tools.link.taps.FrameTap`): each decoded frame goes to the ``.tlog``
(:class:`gcs_tools.recording.tlog.TlogWriter`) and to the
:class:`gcs_tools.recording.tlog.TelemetryMapper` that feeds the ``.rrd``
(:class:`gcs_tools.recording.recorder.Recorder`, ``sim_time`` timeline from the vehicle's own time
stamps), the same mapping as ``f16-gcs record`` and ``convert_tlog``. The telemetry CSV
(``--out``) holds one row per telemetry sample (one per ATTITUDE, at the autopilot's
telemetry rate, not simulate's 100 Hz control-rate record: the live run sees only what the
autopilot streams). Expectations are checked on those rows.
"""

from __future__ import annotations

import asyncio
import csv
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from gcs_tools.flight.commands import entry_commands, wire_command
from gcs_tools.flight.scenario import (
    TELEMETRY_FIELDS,
    AfterStep,
    CommandStep,
    Expectation,
    Scenario,
    ScenarioError,
    WaitStep,
)
from gcs_tools.link.client import (
    DEFAULT_ENDPOINT,
    CommandRefused,
    ConnectionTimeout,
    GcsClient,
    Telemetry,
)
from sitl.units import RAD_TO_DEG

__all__ = ["ExpectationResult", "LiveConfig", "LiveResult", "LiveRunError",
           "check_expectations", "fly", "offline_series", "run_live", "write_live_outputs"]



class LiveRunError(RuntimeError):
    """The link died (no vehicle, telemetry stopped)."""


@dataclass(frozen=True)
class LiveConfig:
    """How to connect and what to record."""

    connect: str = DEFAULT_ENDPOINT
    """Autopilot endpoint (``udpin:HOST:PORT`` or ``udpout:HOST:PORT``)."""
    connect_timeout_s: float = 15.0
    """Wall time for the vehicle's HEARTBEAT and first telemetry sample [s]."""
    stall_s: float = 10.0
    """Wall time without a new telemetry sample that ends the run as a dead link [s]."""
    ack_timeout_s: float = 1.0
    """Wall time per COMMAND_ACK attempt [s] (the client retries 3 times)."""
    record: Path | None = None
    """``.rrd`` written as the flight goes."""
    tlog: Path | None = None
    """MAVLink ``.tlog`` of both directions."""
    signing_key: Path | None = None
    """MAVLink 2 signing key file (``--signing-key``); None: unsigned."""


@dataclass(frozen=True)
class ExpectationResult:
    """The verdict on one ``expect`` entry."""

    index: int
    text: str
    """The expectation (``expect[1] nz_g max 3``)."""
    ok: bool
    detail: str
    """What was seen (``final 4001.2``, ``max 2.31``)."""


@dataclass
class LiveResult:
    """What a live run did."""

    scenario: str
    rows: list[dict[str, Any]] = field(default_factory=list)
    """One per telemetry sample: ``time_s`` (from the run's start), ``sim_time_s`` (the
    vehicle's) and :data:`TELEMETRY_FIELDS`."""
    steps: list[dict[str, Any]] = field(default_factory=list)
    """Per entry flown: index, kind, time_s, text, result."""
    failures: list[str] = field(default_factory=list)
    """Why the run failed (refusals, wait timeouts, dead link, failed expectations)."""
    expectations: list[ExpectationResult] = field(default_factory=list)
    t0_s: float | None = None
    """Vehicle sim time at the start of the run [s]."""

    @property
    def ok(self) -> bool:
        return not self.failures


# === expectations (live and offline) ======================================================
def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def check_expectations(expect: Sequence[Expectation],
                       series: Mapping[str, Sequence[Any]]) -> list[ExpectationResult]:
    """Each expectation on ``series`` (field -> values in time order; None / NaN = missing):
    final-value checks use the last value present, ``max``/``min`` every finite value."""
    out = []
    for i, e in enumerate(expect):
        values = [v for v in series.get(e.field, ()) if v is not None
                  and (isinstance(v, str) or _finite(v))]
        parts, seen, ok = [], [], True
        cond = e.final_condition()
        if cond is not None:
            parts.append(cond.describe())
            final = values[-1] if values else None
            seen.append(f"final {final:.6g}" if _finite(final) else f"final {final}")
            ok &= cond.holds(final)
        nums = [float(v) for v in values if _finite(v)]
        if e.max is not None:
            parts.append(f"max {e.max:g}")
            seen.append(f"max {max(nums):.6g}" if nums else "max: no values")
            ok &= bool(nums) and max(nums) <= e.max
        if e.min is not None:
            parts.append(f"min {e.min:g}")
            seen.append(f"min {min(nums):.6g}" if nums else "min: no values")
            ok &= bool(nums) and min(nums) >= e.min
        out.append(ExpectationResult(i, f"expect[{i}] {e.field} {', '.join(parts)}", ok,
                                     ", ".join(seen)))
    return out


_OFFLINE_NAMES = {"time_s": "t_s", "roll_deg": "phi_deg", "pitch_deg": "theta_deg",
                  "heading_deg": "psi_deg", "roll_ref_deg": "phi_ref_deg"}


def offline_series(result: Any) -> dict[str, list[Any]]:
    """:data:`TELEMETRY_FIELDS` of an offline record
    (``gcs_tools.flight.simulate.SimulationResult``, from ``simulate`` or ``--launch``), for
    :func:`check_expectations`."""
    out: dict[str, list[Any]] = {"mode": list(result.modes)}
    for name in TELEMETRY_FIELDS:
        col = result.columns.get(_OFFLINE_NAMES.get(name, name))
        if col is None:
            continue
        vals = [float(v) for v in col]
        if name == "heading_deg":
            vals = [v % 360.0 for v in vals]
        out[name] = vals
    return out


# === telemetry rows =======================================================================
def telemetry_row(s: Telemetry, t0_s: float) -> dict[str, Any]:
    """A telemetry sample as :data:`TELEMETRY_FIELDS` (degrees, time from ``t0_s``)."""
    def deg(v: float | None) -> float | None:
        return None if v is None else v * RAD_TO_DEG

    t = s.time_s
    return {
        "time_s": None if t is None else t - t0_s, "sim_time_s": t,
        "altitude_m": s.altitude_m, "airspeed_mps": s.airspeed_mps,
        "climb_rate_mps": s.climb_rate_mps, "nz_g": s.nz_g, "alpha_deg": deg(s.alpha_rad),
        "beta_deg": deg(s.beta_rad), "roll_deg": deg(s.roll_rad),
        "pitch_deg": deg(s.pitch_rad), "heading_deg": deg(s.heading_rad),
        "throttle": s.throttle, "elevator_deg": deg(s.elevator_rad),
        "aileron_deg": deg(s.aileron_rad), "rudder_deg": deg(s.rudder_rad),
        "altitude_ref_m": s.altitude_ref_m, "airspeed_ref_mps": s.airspeed_ref_mps,
        "climb_rate_ref_mps": s.climb_rate_ref_mps, "nz_ref_g": s.nz_ref_g,
        "alpha_ref_deg": deg(s.alpha_ref_rad), "roll_ref_deg": deg(s.roll_ref_rad),
        "mode": s.mode,
    }


CSV_COLUMNS: tuple[str, ...] = ("time_s", "sim_time_s",
                                *(f for f in TELEMETRY_FIELDS if f != "time_s"))
"""Columns of the live ``telemetry.csv``."""


# === recording =========================================================================
class _Recording:
    """The run's tlog and Rerun recording, fed by a datagram tap on the client (the
    ``f16-gcs record`` mapping)."""

    def __init__(self, record: Path | None, tlog: Path | None) -> None:
        from gcs_tools.link.taps import FrameTap
        from gcs_tools.recording.tlog import TelemetryMapper, TlogWriter

        self.writer = TlogWriter(tlog) if tlog is not None else None
        self.rec: Any = None
        self.mapper: Any = None
        sinks: list[Any] = []
        if self.writer is not None:
            writer = self.writer
            sinks.append(lambda m, t_us: writer.write(m.get_msgbuf(), t_us))
        if record is not None:
            from gcs_tools.recording.recorder import Recorder

            self.rec = Recorder.open(path=record, wall_timeline=True, handle_signals=False)
            self.mapper = TelemetryMapper(self.rec, time_source="boot")
            sinks.append(self.mapper.feed)
        self.tap = FrameTap(sinks)

    def close(self) -> None:
        try:
            if self.mapper is not None:
                self.mapper.finish()
        finally:
            if self.rec is not None:
                self.rec.close()
            if self.writer is not None:
                self.writer.close()


# === progress =============================================================================
class _Progress:
    """tqdm on a terminal, else one plain line per step (stderr)."""

    def __init__(self, name: str, total: int) -> None:
        self.bar: Any = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=name, unit="step", file=sys.stderr)
        self.name = name
        self.total = total

    def step(self, n: int, text: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(text[:60])
            self.bar.update(1)
        else:
            print(f"f16-gcs run: [{n}/{self.total}] {text}", file=sys.stderr, flush=True)

    def note(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(f"f16-gcs run: {text}", file=sys.stderr)
        else:
            print(f"f16-gcs run: {text}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# === flying ===============================================================================
def _describe(step: CommandStep | AfterStep) -> str:
    keys = step.model_dump(exclude={"at_s", "after_s"}, exclude_none=True)
    return " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                    for k, v in keys.items())


async def _send_entry(c: GcsClient, step: CommandStep | AfterStep, index: int,
                      alpha0_deg: float) -> None:
    """The entry's commands (:func:`gcs_tools.flight.commands.entry_commands`, the offline
    order and wire form), each awaiting its ACK."""
    from autopilot.commands import SetParam
    from gcs_tools.link.protocol import ParamRefused

    for cmd in entry_commands(step, index, alpha0_deg):
        if isinstance(cmd, SetParam):  # a PARAM_SET, as any ground station sets it
            try:
                await c.param_set(cmd.name, cmd.value)
            except ParamRefused as e:
                raise ScenarioError(f"params.{e.name}: refused: {e.reason}") from None
            continue
        command, params = wire_command(cmd)
        await c.command_long(command, *params)


async def _until(c: GcsClient, pred: Callable[[Telemetry], bool], deadline_s: float,
                 stall_s: float) -> Telemetry | None:
    """The first sample with ``pred`` true, or None once sim time reaches ``deadline_s``;
    :class:`LiveRunError` when no new sample comes for ``stall_s`` of wall time."""
    def safe(s: Telemetry) -> bool:
        try:
            return bool(pred(s))
        except TypeError:
            return False

    while True:
        last = c.latest.time_s
        if last is not None and safe(c.latest):
            return c.latest
        if last is not None and last >= deadline_s:
            return None
        def newer(s: Telemetry, t: float | None = last) -> bool:
            return s.time_s != t

        try:
            await c.wait_for(newer, timeout_s=stall_s)
        except TimeoutError:
            raise LiveRunError(f"telemetry stopped: no new sample for {stall_s:g} s "
                               f"(last sim time {last})") from None


async def fly(scenario: Scenario, cfg: LiveConfig) -> LiveResult:
    """Connect, fly ``scenario``'s steps, record, check the expectations."""
    res = LiveResult(scenario.name)
    recording = _Recording(cfg.record, cfg.tlog) if (cfg.record or cfg.tlog) else None
    prog = _Progress(scenario.name, len(scenario.steps))
    try:
        taps = [recording.tap] if recording is not None else []
        async with GcsClient.connect(cfg.connect, timeout_s=cfg.connect_timeout_s, taps=taps,
                                     ack_timeout_s=cfg.ack_timeout_s,
                                     signing_key=cfg.signing_key) as c:
            first = await c.wait_for(lambda s: s.time_s is not None and s.altitude_m is not None,
                                     timeout_s=cfg.connect_timeout_s)
            assert first.time_s is not None
            t0 = res.t0_s = first.time_s
            alpha0 = (first.alpha_rad or 0.0) * RAD_TO_DEG
            end = t0 + scenario.duration_s
            prog.note(f"connected to {c.endpoint}: vehicle at sim time {t0:.2f} s, mode "
                      f"{first.mode}, altitude {first.altitude_m:.1f} m; flying "
                      f"{scenario.duration_s:g} s")

            async def collect() -> None:
                async for s in c.telemetry(maxsize=100_000):
                    if s.time_s is not None and s.time_s >= t0:
                        res.rows.append(telemetry_row(s, t0))

            collector = asyncio.create_task(collect())
            res.rows.append(telemetry_row(first, t0))
            try:
                await _fly_steps(c, scenario, cfg, res, prog, t0, end, alpha0)
                if not res.failures:  # fly out the rest of the run
                    await _until(c, lambda s: False, end, cfg.stall_s)
            except LiveRunError as e:
                res.failures.append(str(e))
            finally:
                collector.cancel()
                await asyncio.gather(collector, return_exceptions=True)
    except ConnectionTimeout as e:
        res.failures.append(str(e))
    except TimeoutError as e:
        res.failures.append(f"no telemetry from the vehicle: {e}")
    finally:
        prog.close()
        if recording is not None:
            recording.close()
    res.expectations = check_expectations(
        scenario.expect, {f: [r.get(f) for r in res.rows] for f in TELEMETRY_FIELDS})
    res.failures += [f"{e.text}: FAILED ({e.detail})" for e in res.expectations if not e.ok]
    return res


async def _fly_steps(c: GcsClient, scenario: Scenario, cfg: LiveConfig, res: LiveResult,
                     prog: _Progress, t0: float, end: float, alpha0: float) -> None:
    prev = t0
    for i, step in enumerate(scenario.steps):
        if isinstance(step, WaitStep):
            start = c.latest.time_s or prev
            deadline = min(start + step.timeout_s, end)
            def met(s: Telemetry, w: WaitStep = step) -> bool:
                return _wait_holds(w, s, t0)

            got = await _until(c, met, deadline, cfg.stall_s)
            if got is None or got.time_s is None:
                row = telemetry_row(c.latest, t0)
                seen = ", ".join(f"{k}={_fmt(row.get(k))}" for k in step.wait)
                why = ("the run's end" if deadline >= end and start + step.timeout_s > end
                       else f"timeout_s {step.timeout_s:g} s")
                msg = (f"commands[{i}]: wait {step.describe()}: not met by {why} "
                       f"(t = {(c.latest.time_s or t0) - t0:.2f} s; last {seen})")
                res.steps.append(dict(index=i, kind="wait", time_s=None, text=step.describe(),
                                      result="TIMEOUT"))
                res.failures.append(msg)
                prog.note(msg)
                return
            prev = got.time_s
            res.steps.append(dict(index=i, kind="wait", time_s=prev - t0,
                                  text=step.describe(), result="MET"))
            prog.step(i + 1, f"t={prev - t0:.2f} s commands[{i}]: wait {step.describe()}: met")
            continue
        due = t0 + step.at_s if isinstance(step, CommandStep) else prev + step.after_s
        if due > end:
            msg = (f"commands[{i}]: due at t = {due - t0:.2f} s, after the end of the run "
                   f"(duration_s {scenario.duration_s:g} s)")
            res.failures.append(msg)
            prog.note(msg)
            return
        await _until(c, lambda s: False, due, cfg.stall_s)  # sim time reaches due
        prev = due
        sent_at = (c.latest.time_s or due) - t0
        text = _describe(step)
        try:
            await _send_entry(c, step, i, alpha0)
        except ScenarioError as e:
            msg = f"commands[{i}] at t = {sent_at:.2f} s: {text}: {e}"
            res.steps.append(dict(index=i, kind="command", time_s=sent_at, text=text,
                                  result="INVALID", reason=str(e)))
            res.failures.append(msg)
            prog.note(msg)
            return
        except CommandRefused as e:
            msg = (f"commands[{i}] at t = {sent_at:.2f} s: {text}: refused "
                   f"({e.result_name})" + (f": {e.reason}" if e.reason else ""))
            res.steps.append(dict(index=i, kind="command", time_s=sent_at, text=text,
                                  result=e.result_name, reason=e.reason))
            res.failures.append(msg)
            prog.note(msg)
            return
        res.steps.append(dict(index=i, kind="command", time_s=sent_at, text=text,
                              result="ACCEPTED"))
        prog.step(i + 1, f"t={sent_at:.2f} s commands[{i}]: {text}: ACCEPTED")


def _wait_holds(w: WaitStep, s: Telemetry, t0: float) -> bool:
    row = telemetry_row(s, t0)
    return all(cond.holds(row.get(k)) for k, cond in w.wait.items())


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def run_live(scenario: Scenario, cfg: LiveConfig) -> LiveResult:
    """:func:`fly` in a fresh event loop."""
    return asyncio.run(fly(scenario, cfg))


# === outputs ==============================================================================
def _json_clean(o: Any) -> Any:
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _json_clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_json_clean(v) for v in o]
    return o


def write_report(path: Path, scenario: str, ok: bool, failures: list[str],
                 expectations: list[ExpectationResult], **extra: Any) -> None:
    """The expectations report (``report.json``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = dict(scenario=scenario, ok=ok, failures=failures,
               expectations=[asdict(e) for e in expectations], **extra)
    path.write_text(json.dumps(_json_clean(doc), indent=2) + "\n", encoding="utf-8")


def write_live_outputs(res: LiveResult, out_dir: Path) -> Path:
    """``telemetry.csv`` (one row per telemetry sample) and ``report.json``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with (out_dir / "telemetry.csv").open("w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in res.rows:
            w.writerow(["" if r.get(k) is None else
                        (f"{r[k]:.9g}" if isinstance(r[k], float) else r[k])
                        for k in CSV_COLUMNS])
    write_report(out_dir / "report.json", res.scenario, res.ok, res.failures,
                 res.expectations, t0_sim_time_s=res.t0_s, samples=len(res.rows),
                 steps=res.steps)
    return out_dir
