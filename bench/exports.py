"""Benchmark: the Crazyswarm2 and Skybrush exports of one show, today's code and a baseline
revision side by side in the same process.

For each: pieces per drone and parts, the largest distance between the polynomials (evaluated
in float32, as the Crazyflie does) and the dense certified trajectory, whether every CSV loads
the way upstream ``loadcsv`` reads it (no ``ndmin``), whether ``crazyflies.yaml`` has the keys
launch.py and the C++ server need, the .skyc's Bézier points and fit; then ``fly_show.py`` run
against the recording stand-in of ``crazyflie_py`` (tests/recording_standin; ROS 2 cannot be
installed here): start commands per part and the time from the first drone's start command to
the last one's (the stand-in's virtual clock and the wall clock; no radio is modelled).

    .venv/bin/python bench/exports.py SHOW_FOLDER [--version N] [--baseline 770bcc4]

SHOW_FOLDER is a saved show (``swarmgpt create ... --out SHOW_FOLDER``) that flies from the ground
and back. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from baseline import load_baseline
from swarmgpt.export import crazyswarm, piecewise, skyc
from swarmgpt.safety.types import Trajectories
from swarmgpt.show import load_show

REPOSITORY = Path(__file__).resolve().parents[1]
STANDIN = REPOSITORY / "tests" / "recording_standin"


def fit_figures(folder: Path, trajectories: Trajectories) -> dict:
    """Pieces, parts and the float32 fit error of a crazyswarm folder; whether upstream's
    loadcsv reading (np.loadtxt without ndmin) accepts every file."""
    parts = crazyswarm.part_files(folder)
    loads, pieces, error = True, [], 0.0
    t = np.asarray(trajectories.t, dtype=float)
    for n, files in enumerate(parts):
        rows = []
        for f in files:
            data = np.loadtxt(f, delimiter=",", skiprows=1, usecols=range(33))
            loads &= data.ndim == 2
            rows.append(crazyswarm.read_csv(f))
        durations = np.concatenate([p.duration for p in rows])
        whole = piecewise.Pieces(t[0] + np.concatenate([[0.0], np.cumsum(durations)[:-1]]), durations,
                                 np.concatenate([p.coeffs for p in rows]))
        pieces.append(whole.n_pieces)
        error = max(error, float(np.linalg.norm(piecewise.evaluate_float32(whole, t)
                                                - trajectories.pos[n], axis=-1).max()))
    yaml_text = (folder / "crazyflies.yaml").read_text()
    return {"pieces_min": min(pieces), "pieces_max": max(pieces), "pieces_total": sum(pieces),
            "parts_per_drone": max(len(p) for p in parts), "max_fit_error_float32_m": error,
            "every_csv_loads_like_upstream": bool(loads),
            "yaml_has_motion_capture_tracking": "tracking:" in yaml_text,
            "yaml_has_firmware_logging_enabled": "firmware_logging" in yaml_text}


def fly(folder: Path, robots: list[str]) -> dict:
    """Run fly_show.py against the recording stand-in; start commands and their spread."""
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "log.jsonl"
        env = {**os.environ, "PYTHONPATH": str(STANDIN), "RECORDING_STANDIN_LOG": str(log),
               "RECORDING_STANDIN_ROBOTS": ",".join(robots)}
        result = subprocess.run([sys.executable, str(folder / "fly_show.py")], cwd=folder, env=env,
                                capture_output=True, text=True, timeout=600)
        events = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    starts = [e for e in events if e["command"] == "startTrajectory"]
    # A start command addresses its robots at once; group the commands of one part by time.
    by_part: dict[float, list[dict]] = {}
    for e in starts:
        by_part.setdefault(round(e["t"], 3), []).append(e)
    spread_virtual = max((max(e["t"] for e in g) - min(e["t"] for e in g) for g in by_part.values()), default=None)
    spread_wall = max((max(e["wall"] for e in g) - min(e["wall"] for e in g) for g in by_part.values()), default=None)
    return {"returncode": result.returncode, "error": result.stderr.strip().splitlines()[-1:] or None,
            "parts_started": len(by_part),
            "start_commands_per_part": sorted({len(g) for g in by_part.values()}),
            "first_to_last_start_virtual_s": spread_virtual, "first_to_last_start_wall_s": spread_wall,
            "commands": {c: sum(e["command"] == c for e in events) for c in sorted({e["command"] for e in events})}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("show", type=Path, help="a saved show folder")
    parser.add_argument("--version", type=int, default=None, help="its version (default: the current)")
    parser.add_argument("--baseline", default="770bcc4")
    args = parser.parse_args()
    show = load_show(args.show, args.version)
    trajectories, config = show.current.trajectories, show.config
    arrays = trajectories.arrays()
    old = load_baseline(args.baseline)
    import importlib
    old_crazyswarm = importlib.import_module(f"{old.__name__}.export.crazyswarm")
    old_skyc = importlib.import_module(f"{old.__name__}.export.skyc")
    old_trajectories = old.safety.types.Trajectories(**{k: (float(v) if k.endswith("rate_hz") else v)
                                                        for k, v in arrays.items()
                                                        if k in old.safety.types.Trajectories.__dataclass_fields__})
    settings = config.to_dict()
    settings["swarm"].pop("ground", None)  # a later key than the baseline
    old_config = old.config.config_from_dict(settings)
    robots = [crazyswarm.robot_name(n) for n in range(trajectories.n_drones)]
    report = {"machine": f"{platform.node()} ({os.cpu_count()} cores, shared with other sessions)",
              "show": str(args.show), "version": show.current.number, "drones": trajectories.n_drones,
              "flight_s": float(trajectories.t[-1] - trajectories.t[0]), "t0_s": float(trajectories.t[0])}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for label, module, traj, conf in (("today", crazyswarm, trajectories, config),
                                          (f"baseline_{args.baseline}", old_crazyswarm, old_trajectories, old_config)):
            started = time.perf_counter()
            module.write(traj, conf, scratch / label)
            entry = {"export_s": time.perf_counter() - started, **fit_figures(scratch / label, trajectories)}
            entry["fly_show"] = fly(scratch / label, robots)
            report[f"crazyswarm_{label}"] = entry
        for label, module, traj, conf in (("today", skyc, trajectories, config),
                                          (f"baseline_{args.baseline}", old_skyc, old_trajectories, old_config)):
            started = time.perf_counter()
            path = module.write(traj, conf, scratch / f"{label}.skyc")
            seconds = time.perf_counter() - started
            parsed = skyc.read(path)
            lead = -float(trajectories.t[0]) if label == "today" else 0.0
            flown = parsed.positions(np.asarray(trajectories.t) + lead)
            report[f"skyc_{label}"] = {
                "export_s": seconds, "bytes": path.stat().st_size,
                "points_max": max(len(d["trajectory"]["points"]) for d in parsed.drones),
                "max_fit_error_m": float(np.linalg.norm(flown - trajectories.pos, axis=-1).max()),
                "home_z_max_m": max(d["home"][2] for d in parsed.drones),
                "last_point_z_max_m": max(d["trajectory"]["points"][-1][1][2] for d in parsed.drones),
                "takeoffTime": parsed.drones[0]["trajectory"].get("takeoffTime")}
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
