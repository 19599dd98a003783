"""Crazyswarm2 export of ground-to-ground shows, read the way upstream reads it.

Each expectation names the upstream file it comes from, in IMRCLab/crazyswarm2 at commit
f6154e2d51791a41e6f320c1ee166f782be02a20 (2026-07-20), read from a snapshot; CI has no snapshot,
so the tests re-implement only the documented reading, never upstream's code:

- ``crazyflie_py/crazyflie_py/uav_trajectory.py`` ``Trajectory.loadcsv``: ``np.loadtxt(f,
  delimiter=',', skiprows=1, usecols=range(33))`` without ``ndmin=2``, then ``data[:, 0]``: a file
  with one row raises IndexError; columns duration, x^0..x^7, y^0..y^7, z^0..z^7, yaw^0..yaw^7.
- ``crazyflie/launch/launch.py`` ``parse_yaml``: ``crazyflies['robots'][name]['enabled']``,
  ``['type']``, ``['initial_position']``; for fileversion >= 2
  ``robot_types[type]['motion_capture']['tracking']`` (== "librigidbodytracker" to track it),
  ``['marker']``, ``['dynamics']``.
- ``crazyflie/src/crazyflie_server.cpp``: ``robots.<name>.enabled`` get<bool>, ``.type``
  get<std::string>, ``.uri``, ``.initial_position`` declared from the overrides (must exist);
  the firmware_logging map merged from ``all.``, ``robot_types.<type>.``, ``robots.<name>.``, then
  ``log_config_map["enabled"].get<bool>()`` (line 429, throws when unset) and, when enabled,
  ``default_topics.<topic>.frequency`` get<int>.
- ``crazyflie_server_py/crazyflie_server_py/crazyflie_server.py``: ``robots[name]['enabled']``,
  ``['type']``, ``['uri']``; ``firmware_logging.enabled`` looked up in all / robot_types / robots
  (KeyError tolerated); the trajectory upload callback (lines 1078-1106) writes
  ``trajectory_mem.write_data_sync()`` at byte 0 whatever the piece offset.
- ``crazyflie_py/crazyflie_py/crazyflie.py``: ``CrazyflieServer.startTrajectory`` is the
  broadcast ("all/start_trajectory"), ``Crazyflie.uploadTrajectory(trajectoryId, pieceOffset,
  trajectory)`` per drone.
- Firmware budget: 31 poly4d pieces of 132 B in the 4096 B trajectory memory
  (bitcraze crazyflie-firmware ``crtp_commander_high_level.c``; cflib ``Poly4D.pack``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ground_shows import GROUND_Z, ground_show
from swarmgpt.errors import ExportError
from swarmgpt.export import crazyswarm, piecewise
from test_sim_factory import circle_trajectories, config_for

STANDIN = Path(__file__).resolve().parent / "recording_standin"
HEADER = ("duration,x^0,x^1,x^2,x^3,x^4,x^5,x^6,x^7,y^0,y^1,y^2,y^3,y^4,y^5,y^6,y^7,"
          "z^0,z^1,z^2,z^3,z^4,z^5,z^6,z^7,yaw^0,yaw^1,yaw^2,yaw^3,yaw^4,yaw^5,yaw^6,yaw^7,")


@pytest.fixture(scope="module")
def show():
    return ground_show(3)


@pytest.fixture(scope="module")
def long_show():
    """Needs more than 31 pieces per drone even at 1 cm: split into parts."""
    return ground_show(4, legs=24, leg_s=1.0)


def loadcsv_rows(path: Path) -> np.ndarray:
    """The CSV read exactly as upstream ``loadcsv`` reads it (no ndmin): (pieces, 33)."""
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=range(33))
    data[:, 0]  # upstream indexes rows like this; a one-row file raises IndexError here
    return data


def rows_at(rows: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions (S, 3) of upstream rows at local times from the file's start, in float32 as the
    Crazyflie evaluates them."""
    starts = np.concatenate([[0.0], np.cumsum(rows[:, 0])[:-1]])
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(rows) - 1)
    local = (times - starts[index]).astype(np.float32)
    out = np.zeros((times.size, 3), np.float32)
    for axis in range(3):
        coeffs = rows[index, 1 + 8 * axis:9 + 8 * axis].astype(np.float32)
        for k in range(7, -1, -1):
            out[:, axis] = out[:, axis] * local + coeffs[:, k]
    return out


def run_fly_show(folder: Path, log: Path, interrupt_at: float | None = None,
                 upload_s: float = 0.0) -> tuple[list[dict], str]:
    """Run the exported fly_show.py against the recording stand-in of crazyflie_py."""
    robots = json.loads((folder / "show.json").read_text())["robots"]
    env = {**os.environ, "PYTHONPATH": str(STANDIN), "RECORDING_STANDIN_LOG": str(log),
           "RECORDING_STANDIN_ROBOTS": ",".join(robots), "RECORDING_STANDIN_UPLOAD_S": str(upload_s)}
    if interrupt_at is not None:
        env["RECORDING_STANDIN_INTERRUPT_AT"] = str(interrupt_at)
    result = subprocess.run([sys.executable, str(folder / "fly_show.py")], env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return [json.loads(line) for line in log.read_text().splitlines()], result.stdout


def test_every_part_loads_the_way_upstream_reads_it_and_flies_the_certified_trajectory(show, tmp_path):
    trajectories, config = show
    result = crazyswarm.write(trajectories, config, tmp_path / "cs")
    assert result.backends == ("cpp", "cflib") and result.part_starts == (trajectories.t[0],)
    assert result.max_fit_error_m <= result.tol_m == 0.005
    t = trajectories.t
    for n, (part,) in enumerate(result.parts):
        assert part.read_text().splitlines()[0] == HEADER
        rows = loadcsv_rows(part)
        assert 2 <= rows.shape[0] == result.pieces[n] <= crazyswarm.MEMORY_PIECES
        assert rows[:, 0].sum() == pytest.approx(t[-1] - t[0])
        np.testing.assert_array_equal(rows[:, 25:], 0.0)  # yaw
        flown = rows_at(rows, t - t[0])
        assert np.linalg.norm(flown - trajectories.pos[n], axis=-1).max() <= 0.005 + 1e-6
        # It starts and ends on the ground, at rest.
        np.testing.assert_allclose(flown[[0, -1], 2], GROUND_Z, atol=1e-4)
    again = crazyswarm.as_trajectories(tmp_path / "cs", trajectories)
    np.testing.assert_allclose(again.t, trajectories.t, atol=1e-9)
    assert np.abs(again.pos - trajectories.pos).max() < 0.005


def test_pieces_join_with_continuous_derivatives(show):
    trajectories, _ = show
    fitted = crazyswarm.fit_drone(trajectories.t, trajectories.pos[0], trajectories.vel[0],
                                  trajectories.acc[0], 0.002)
    assert fitted.n_pieces > 1
    for k in range(fitted.n_pieces - 1):
        coeffs, following = fitted.coeffs[k], fitted.coeffs[k + 1]
        for order in range(4):  # position, velocity, acceleration, jerk
            end = piecewise.polyval(coeffs, np.array([fitted.duration[k]]))[0]
            np.testing.assert_allclose(end, following[0], atol=1e-6 * 10 ** order)
            coeffs, following = piecewise.derivative(coeffs), piecewise.derivative(following)


def test_a_one_piece_fit_is_written_as_two_exact_halves(tmp_path):
    full, config = ground_show(2)
    # The first 0.3 s: the drones barely lift (12 mm), and one polynomial fits the lot.
    trajectories = dataclasses.replace(full, t=full.t[:31], pos=full.pos[:, :31], vel=full.vel[:, :31],
                                       acc=full.acc[:, :31])
    derivatives = np.stack([trajectories.pos[0], trajectories.vel[0], trajectories.acc[0],
                            crazyswarm.jerk(trajectories.t, trajectories.acc[0])])
    whole = piecewise.fit(trajectories.t, derivatives, 0.005)
    assert whole.n_pieces == 1
    result = crazyswarm.write(trajectories, config, tmp_path / "cs")
    for (part,), pieces in zip(result.parts, result.pieces):
        assert loadcsv_rows(part).shape[0] == pieces == 2
    halves = crazyswarm.read_csv(result.parts[0][0])
    local = np.linspace(0, whole.duration[0], 101)
    np.testing.assert_allclose(piecewise.evaluate(halves, local),
                               piecewise.polyval(whole.coeffs[0], local), atol=1e-9)


def test_a_show_fits_one_upload_at_a_coarser_tolerance_when_it_can(tmp_path):
    trajectories, config = ground_show(4, legs=16, leg_s=1.5)
    strict = crazyswarm.fit_drone(trajectories.t, trajectories.pos[0], trajectories.vel[0],
                                  trajectories.acc[0], 0.005)
    assert strict.n_pieces > crazyswarm.MEMORY_PIECES
    result = crazyswarm.write(trajectories, config, tmp_path / "cs")
    assert len(result.part_starts) == 1 and result.backends == ("cpp", "cflib")
    assert 0.005 < result.tol_m <= 0.01 and result.max_fit_error_m <= result.tol_m + 1e-6
    assert max(result.pieces) <= crazyswarm.MEMORY_PIECES
    assert "both server backends" in (tmp_path / "cs" / "README.md").read_text()


def test_a_long_show_is_split_at_the_same_times_for_every_drone(long_show, tmp_path):
    trajectories, config = long_show
    result = crazyswarm.write(trajectories, config, tmp_path / "cs")
    assert len(result.part_starts) >= 3 and result.backends == ("cpp",)
    t0 = trajectories.t[0]
    for n, parts in enumerate(result.parts):
        assert [p.name for p in parts] == [f"cf{n}_part{k + 1}.csv" for k in range(len(parts))]
        rows = [loadcsv_rows(p) for p in parts]
        assert all(2 <= r.shape[0] <= crazyswarm.PART_PIECES for r in rows)
        starts = t0 + np.concatenate([[0.0], np.cumsum([r[:, 0].sum() for r in rows])[:-1]])
        np.testing.assert_allclose(starts, result.part_starts, atol=1e-6)
    _, pos, _, _ = crazyswarm.evaluate_folder(tmp_path / "cs", rate_hz=100.0)
    assert np.abs(pos - trajectories.pos).max() <= 0.005 + 1e-9
    readme = (tmp_path / "cs" / "README.md").read_text()
    assert "backend:=cpp" in readme and "byte 0" in readme


def _flatten(tree: dict, prefix: str = "") -> dict:
    """ROS 2 parameter overrides as the C++ server sees them: dotted names → values."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def test_crazyflies_yaml_has_what_launch_py_and_both_servers_read(show, tmp_path):
    trajectories, config = show
    crazyswarm.write(trajectories, config, tmp_path / "cs")
    data = yaml.safe_load((tmp_path / "cs" / "crazyflies.yaml").read_text())
    assert data["fileversion"] == 3
    assert sorted(data["robots"]) == ["cf0", "cf1", "cf2"]
    params = _flatten(data)
    for n, (name, robot) in enumerate(sorted(data["robots"].items())):
        assert robot["enabled"] is True and isinstance(robot["uri"], str)
        assert robot["uri"].startswith("radio://")
        robot_type = data["robot_types"][robot["type"]]
        capture = robot_type["motion_capture"]  # launch.py, fileversion >= 2
        assert capture["tracking"] in ("librigidbodytracker", "vendor")
        assert {"marker", "dynamics"} <= set(capture)
        # On the ground, where the trajectory starts.
        np.testing.assert_allclose(robot["initial_position"], trajectories.pos[int(name[2:]), 0], atol=1e-4)
        # crazyflie_server.cpp: all. < robot_types.<type>. < robots.<name>. for firmware_logging.
        logging = {}
        for scope in ("all.", f"robot_types.{robot['type']}.", f"robots.{name}."):
            logging.update({k[len(scope) + len("firmware_logging."):]: v for k, v in params.items()
                            if k.startswith(scope + "firmware_logging.")})
        assert isinstance(logging["enabled"], bool)
        if logging["enabled"]:
            frequencies = [v for k, v in logging.items() if k.endswith(".frequency")]
            assert frequencies and all(isinstance(f, int) and not isinstance(f, bool) for f in frequencies)
    assert isinstance(params["all.broadcasts.num_repeats"], int)


def test_flight_exports_of_a_show_that_starts_in_the_air_are_refused(tmp_path):
    air = circle_trajectories(3, duration=4.0)
    with pytest.raises(ExportError, match=r"crazyswarm: the show starts in the air \(drone \d at "
                                          r"z = 1\.\d\d m.*make it again"):
        crazyswarm.write(air, config_for(air), tmp_path / "cs")
    assert not (tmp_path / "cs").exists()


def test_fly_show_uploads_once_and_starts_every_drone_with_one_broadcast(show, tmp_path):
    trajectories, config = show
    crazyswarm.write(trajectories, config, tmp_path / "cs")
    events, out = run_fly_show(tmp_path / "cs", tmp_path / "log.jsonl")
    names = ["cf0", "cf1", "cf2"]
    uploads = [e for e in events if e["command"] == "uploadTrajectory"]
    assert sorted(e["robots"][0] for e in uploads) == names
    assert all(e["args"]["pieceOffset"] == 0 and e["args"]["trajectoryId"] == 1 for e in uploads)
    starts = [e for e in events if e["command"] == "startTrajectory"]
    assert len(starts) == 1 and starts[0]["robots"] == names  # one broadcast
    assert starts[0]["args"]["relative"] is False and starts[0]["args"]["trajectoryId"] == 1
    assert all(e["t"] <= starts[0]["t"] for e in uploads)
    assert not any(e["command"] in ("takeoff", "goTo") for e in events)  # the trajectory takes off
    land = events[-1]
    assert land["command"] == "land" and land["robots"] == names
    assert land["args"]["targetHeight"] == pytest.approx(GROUND_Z)
    duration = trajectories.t[-1] - trajectories.t[0]
    assert land["t"] - starts[0]["t"] == pytest.approx(duration, abs=0.03)
    song = -trajectories.t[0]
    assert f"the song starts {song:.2f} s after take-off begins" in out and "SONG" in out.split()


def test_fly_show_starts_each_part_on_all_drones_at_once_and_uploads_the_next_in_flight(long_show, tmp_path):
    trajectories, config = long_show
    result = crazyswarm.write(trajectories, config, tmp_path / "cs")
    events, out = run_fly_show(tmp_path / "cs", tmp_path / "log.jsonl")
    assert "backend:=cpp" in out
    starts = [e for e in events if e["command"] == "startTrajectory"]
    assert len(starts) == len(result.part_starts)
    assert all(len(e["robots"]) == 4 for e in starts)
    assert [e["args"]["trajectoryId"] for e in starts] == [k % 2 + 1 for k in range(len(starts))]
    np.testing.assert_allclose([e["t"] - starts[0]["t"] for e in starts],
                               np.array(result.part_starts) - result.part_starts[0], atol=0.03)
    for k, start in enumerate(starts[1:], 1):
        uploads = [e for e in events if e["command"] == "uploadTrajectory"
                   and e["args"]["trajectoryId"] == k % 2 + 1 and starts[k - 1]["t"] <= e["t"] <= start["t"]]
        assert sorted(e["robots"][0] for e in uploads) == ["cf0", "cf1", "cf2", "cf3"]
        assert all(e["args"]["pieceOffset"] == (k % 2) * crazyswarm.PART_PIECES for e in uploads)


def test_slow_uploads_delay_the_next_part_for_every_drone_alike_and_say_so(long_show, tmp_path):
    trajectories, config = long_show
    result = crazyswarm.write(trajectories, config, tmp_path / "cs")
    longest = np.diff(result.part_starts).max()
    upload_s = longest / 2  # four drones: uploading part 2 takes twice as long as any part flies
    events, out = run_fly_show(tmp_path / "cs", tmp_path / "log.jsonl", upload_s=upload_s)
    assert "LATE: part 2 starts" in out
    starts = [e for e in events if e["command"] == "startTrajectory"]
    assert len(starts) == len(result.part_starts) and all(len(e["robots"]) == 4 for e in starts)


def test_ctrl_c_aborts_to_a_vertical_landing_from_where_the_trajectory_was(show, tmp_path):
    trajectories, config = show
    crazyswarm.write(trajectories, config, tmp_path / "cs")
    abort_after = 6.0  # s after the trajectories started: mid-show, in the air
    events, out = run_fly_show(tmp_path / "cs", tmp_path / "log.jsonl", interrupt_at=3.0 + abort_after)
    assert "ABORT" in out
    moves = [e for e in events if e["command"] == "goTo"]
    assert sorted(e["robots"][0] for e in moves) == ["cf0", "cf1", "cf2"]
    assert len({e["args"]["duration"] for e in moves}) == 1  # one duration: gaps shrink linearly
    at = np.searchsorted(trajectories.t, trajectories.t[0] + abort_after)
    for e in moves:
        n = int(e["robots"][0][2:])
        np.testing.assert_allclose(e["args"]["goal"][:2], trajectories.pos[n, at, :2], atol=0.01)
        assert e["args"]["goal"][2] == pytest.approx(GROUND_Z)  # nobody above anybody: all land
    lands = [e for e in events if e["command"] == "land"]
    assert sorted(e["robots"][0] for e in lands) == ["cf0", "cf1", "cf2"]


def test_the_abort_stops_a_drone_above_another_one_envelope_higher(show, tmp_path):
    trajectories, config = show
    crazyswarm.write(trajectories, config, tmp_path / "cs")
    sys.path.insert(0, str(STANDIN))
    try:
        namespace: dict = {"__name__": "fly_show_under_test", "__file__": str(tmp_path / "cs" / "fly_show.py")}
        exec(compile((tmp_path / "cs" / "fly_show.py").read_text(), "fly_show.py", "exec"), namespace)
    finally:
        sys.path.remove(str(STANDIN))
    plan = namespace["abort_plan"](
        {"low": [0.0, 0.0, 0.8], "high": [0.1, 0.0, 1.5], "top": [0.0, 0.1, 2.2], "side": [0.5, 0.0, 1.5]},
        0.0, [0.25, 0.25, 0.6])
    assert plan == {"low": (0.0, True), "high": (0.6, False), "top": (pytest.approx(1.2), False),
                    "side": (0.0, True)}
