"""``f16-gcs run --launch``: the lockstep proof and the launcher's process hygiene.

The same scenario offline (``simulate``), over UDP at ``--speed max`` and over UDP at
``--speed 2`` gives byte-identical ``timeseries.csv`` and ``metrics.json``; a refused command
stops the run non-zero with its reason; no process outlives the launcher (normal end,
refusal, SIGINT; SIGKILL: ``tests/test_launcher_orphans.py``). Plus the sans-IO pieces the
proof rests on: the plant's sim-time hold and the autopilot answering a repeated sample
without stepping twice.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from gcs_tools.cli import main as gcs_main
from gcs_tools.flight.launcher import LaunchConfig, launch
from gcs_tools.flight.scenario import parse_scenario
from gcs_tools.flight.simulate import simulate
from tests.launch_checks import check_launch_identity, our_processes, write_yaml

ROOT = Path(__file__).resolve().parents[1]

SHORT = {
    "name": "short-launch",
    "aircraft": {"aero": "hifi", "xcg": 0.35},
    "trim": {"altitude_m": 4500.0, "airspeed_mps": 175.0},
    "duration_s": 3.0,
    "commands": [
        {"at_s": 0.0, "mode": "PILOT"},
        {"at_s": 0.5, "nz_g": 3.0},
        {"at_s": 1.5, "mode": "ATTITUDE"},
        {"at_s": 2.0, "alpha_delta_deg": 1.3, "roll_deg": 10.0},  # float32-rounded alpha
    ],
}


DISTURBED = {
    **SHORT,
    "name": "short-launch-disturbed",
    "commands": [{**SHORT["commands"][0], "params": {"SPD_FILT_S": 5.0, "SPD_KI": 0.1}},
                 *SHORT["commands"][1:]],
    "disturbances": {"seed": 11, "wind": {"speed_mps": 20.0, "from_deg": 270.0},
                     "turbulence": {"level": "moderate"}, "sensors": "realistic"},
}
"""SHORT in a 20 m/s west wind, moderate turbulence, realistic sensors (issue 11), with the
turbulence speed-law parameters set first (PARAM_SETs over UDP, the handler offline)."""


@pytest.fixture(scope="module")
def short_yaml(tmp_path_factory) -> Path:
    return write_yaml(tmp_path_factory.mktemp("scn") / "short.yaml", SHORT)


def test_offline_udp_max_and_udp_2x_are_byte_identical(short_yaml: Path, tmp_path: Path,
                                                        capsys) -> None:
    check_launch_identity(SHORT, tmp_path, capsys, speeds=("max", "2"),
                          scenario_yaml=short_yaml)
    assert our_processes(str(tmp_path)) == []


def test_launcher_turns_off_the_telemetry_it_does_not_read(tmp_path: Path) -> None:
    """Without a tlog the launcher asks the autopilot for none of its telemetry streams (it
    merges the processes' own logs; at --speed max the streams would cost it more CPU than
    the lockstep pair has to spare), so it receives a few messages per flight, not every
    stream's; with a tlog it keeps them (a tlog is what any ground station sees)."""
    from gcs_tools.recording.tlog import iter_tlog

    scenario = parse_scenario({**SHORT, "duration_s": 10.0})
    received = {}
    for tlog in (None, tmp_path / "launch.tlog"):
        said: list[str] = []
        launch(scenario, tmp_path / ("logs-tlog" if tlog else "logs"), LaunchConfig(tlog=tlog),
               say=said.append)
        m = re.search(r"(\d+) messages received", " ".join(said))
        assert m, said
        received[tlog is not None] = int(m.group(1))
    kinds = {msg.get_type() for _t, msg in iter_tlog(tmp_path / "launch.tlog")}
    assert {"ATTITUDE", "VFR_HUD", "GLOBAL_POSITION_INT"} <= kinds
    assert received[False] * 3 < received[True], received


def test_figures_written(short_yaml: Path, tmp_path: Path) -> None:
    out = tmp_path / "fig"
    assert gcs_main(["run", str(short_yaml), "--launch", "--out", str(out)]) == 0
    assert (out / "attitude.png").read_bytes()[:4] == b"\x89PNG"


def test_refused_command_exits_nonzero_with_reason(tmp_path: Path, capsys) -> None:
    doc = dict(SHORT, name="refused", duration_s=2.0,
               commands=[{"at_s": 0.0, "mode": "PILOT"}, {"at_s": 0.3, "alpha_deg": 5.0}])
    scn = write_yaml(tmp_path / "refused.yaml", doc)
    status = gcs_main(["run", str(scn), "--launch", "--out", str(tmp_path / "out"),
                       "--no-figures"])
    err = capsys.readouterr().err
    assert status == 1
    assert "commands[1]" in err and "TEMPORARILY_REJECTED" in err
    # the STATUSTEXT reason from the autopilot, not just the ACK code
    assert err.split("TEMPORARILY_REJECTED)", 1)[1].strip(": \n")
    assert our_processes(str(tmp_path)) == []
    # offline refuses the same command at the same time
    with pytest.raises(Exception, match="commands\\[1\\].*TEMPORARILY_REJECTED"):
        simulate(parse_scenario(doc))


def test_sigint_stops_both_processes(tmp_path: Path) -> None:
    doc = dict(SHORT, name="long", duration_s=30.0, commands=[{"at_s": 0.0, "mode": "PILOT"}])
    scn = write_yaml(tmp_path / "long.yaml", doc)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "gcs_tools.cli", "run", str(scn), "--launch",
                          "--speed", "1", "--out", str(out)], cwd=ROOT,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        log = out / "logs" / "plant.f64"  # the float64 state log
        while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 0):
            time.sleep(0.05)
        assert log.exists(), "the plant never started"
        assert len(our_processes(str(tmp_path))) >= 3  # launcher, plant, autopilot
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err
    assert "interrupted" in err
    assert our_processes(str(tmp_path)) == []


def test_taken_port_or_dead_process_is_a_clear_error(tmp_path: Path, capsys) -> None:
    from gcs_tools.flight.launcher_procs import ChildProcess, LaunchError

    proc = ChildProcess("f16-sitl", [sys.executable, "-c", "import sys; print('boom', "
                                     "file=sys.stderr); sys.exit(3)"])
    with pytest.raises(LaunchError, match="(?s)exited with status 3.*boom"):
        proc.listening(10)
    proc.stop(1)


# --- sans-IO pieces ----------------------------------------------------------------------

def _server(hold_at_s=0.0):
    from sitl.clock import MAX_SPEED, PacingConfig
    from sitl.plant import PlantConfig, build_params
    from sitl.server import PlantServer, ServerConfig
    from sitl.trim import TrimTarget, trim

    cfg = PlantConfig()
    params = build_params(cfg)
    tr = trim(TrimTarget(4500.0, 175.0), cfg, params)
    return PlantServer(ServerConfig(pacing=PacingConfig(speed=MAX_SPEED), hold_at_s=hold_at_s,
                                    record=True), params, tr.state,
                       np.asarray(tr.controls, float), 0.0)


def _hold_cmd(t_s: float) -> bytes:
    m = mav.MAVLink(None, 255, 190)
    return mav.MAVLink_command_long_message(1, 51, 31012, 0, t_s, 0, 0, 0, 0, 0, 0).pack(m)


def _heartbeat() -> bytes:
    m = mav.MAVLink(None, 1, 1)
    return mav.MAVLink_heartbeat_message(1, 0, 0, 0, 0, 3).pack(m)


def test_plant_hold_primes_at_start_then_holds_and_releases() -> None:
    from autopilot.mavlink.codec import encode_actuator_controls

    s = _server()
    ap, gcs = ("127.0.0.1", 1000), ("127.0.0.1", 2000)
    assert s.datagrams_to_send() == [] and s.held
    s.on_datagram(_hold_cmd(0.0), gcs, 0.0)  # ACK + HOLD notice to the launcher
    out = s.datagrams_to_send()
    assert [a for _, a in out] == [gcs, gcs]
    s.on_datagram(_heartbeat(), ap, 0.01)  # primed once with sample 0
    s.on_datagram(_heartbeat(), ap, 0.2)  # ... and only once
    sent = s.datagrams_to_send()
    assert len(sent) == 1 and sent[0][1] == ap
    s.on_datagram(_hold_cmd(0.02), gcs, 0.3)  # release: sample 0 again, hold at step 2
    frames = [d for d, a in s.datagrams_to_send() if a == ap]
    assert len(frames) == 1 and frames[0] == sent[0][0]
    for k in range(2):
        s.on_datagram(encode_actuator_controls(k * 10_000, 0.0, 0.0, 0.0, 0.5, k), ap, 0.4)
    assert s.time_us == 20_000 and s.held
    out = s.datagrams_to_send()
    assert [a for _, a in out] == [ap, gcs]  # sample 1 to the autopilot, HOLD to the launcher
    assert [t for t, _x, _u in s.take_released()] == [0, 10_000]
    s.on_datagram(_hold_cmd(-1.0), gcs, 0.5)  # cleared: sample 2 goes out
    assert [a for _, a in s.datagrams_to_send()] == [gcs, ap]


def test_autopilot_answers_a_repeated_sample_without_stepping_twice() -> None:
    from autopilot.mavlink.node import AutopilotNode, NodeConfig
    from sitl.sensors import plant_datagram

    s = _server(None)
    node = AutopilotNode(NodeConfig(record=True))
    d0 = plant_datagram(0, s.x, s.u, s._params, 0)
    node.feed_plant(d0, ("p", 1), 0.0)
    node.feed_plant(d0, ("p", 1), 0.6)  # the plant re-sent it
    replies = node.plant_datagrams()
    assert len(replies) == 2 and replies[0] == replies[1]
    assert len(node.take_records()) == 1 and node.plant_repeats == 1


def test_autopilot_prime_first_frame_resets_then_flies_on_repeat() -> None:
    from autopilot.mavlink.node import AutopilotNode, NodeConfig
    from sitl.sensors import plant_datagram

    s = _server(None)
    node = AutopilotNode(NodeConfig(record=True, prime_first_frame=True))
    d0 = plant_datagram(0, s.x, s.u, s._params, 0)
    node.feed_plant(d0, ("p", 1), 0.0)
    assert node.core.is_reset and node.plant_datagrams() == [] and node.take_records() == []
    node.feed_plant(d0, ("p", 1), 0.1)
    assert len(node.plant_datagrams()) == 1 and len(node.take_records()) == 1


def test_disturbed_offline_and_udp_are_byte_identical(tmp_path: Path, capsys) -> None:
    """The sections go to the plant as its --environment file: the same seed gives the same
    turbulence and sensor draws on both paths, the same wind columns from the plant's log."""
    offline = check_launch_identity(DISTURBED, tmp_path, capsys)
    header = (offline / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[-7:] == ["wind_n_mps", "wind_e_mps", "wind_d_mps", "ground_speed_mps",
                           "course_deg", "north_m", "east_m"]
    assert our_processes(str(tmp_path)) == []


FAULTED = {
    **SHORT,
    "name": "short-launch-faulted",
    "disturbances": {"actuator_faults": [
        {"surface": "elevator", "kind": "effectiveness", "scale": 0.5, "start_s": 1.0},
        {"surface": "aileron", "kind": "effectiveness", "scale": 0.7, "start_s": 2.003}]},
}
"""SHORT losing half its elevator effectiveness at 1 s (during the 3 g pull) and 30 % of its
aileron's at 2.003 s (between two control steps): the forces, hence ``nz_g``, change."""


def test_faulted_offline_and_udp_are_byte_identical(tmp_path: Path, capsys) -> None:
    """The launcher rebuilds the outputs with the parameters the plant flew at each row (an
    effectiveness fault changes the forces from the row after its plant step), not with the
    fault-free ones: the faulted run's nz_g is the offline loop's."""
    from gcs_tools.flight.launcher import params_by_row
    from gcs_tools.flight.simulate import trim_scenario

    scenario = parse_scenario(FAULTED)
    params = trim_scenario(scenario)[0]
    rows = params_by_row(scenario, params, 301)
    changed = [k for k in range(1, 301) if rows[k] is not rows[k - 1]]
    assert changed == [101, 201], changed  # the rows after plant steps 200 and 401
    assert not np.array_equal(rows[101], params) and not np.array_equal(rows[201], rows[101])
    check_launch_identity(FAULTED, tmp_path, capsys, offline=scenario)
    assert our_processes(str(tmp_path)) == []
