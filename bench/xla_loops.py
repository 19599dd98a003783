"""XLA's loop compilation on the CPU: the safety filter with swarmgpt's setting and with XLA's own.

swarmgpt raises XLA's "small while loop" threshold (``swarmgpt.XLA_SMALL_LOOP_BYTES``) so that
the solver's iteration loop is compiled as one kernel instead of dispatched operation by
operation. XLA reads the option once per process, so the two settings cannot share a process:
each measurement runs in a child process, the settings taking turns (``--repeat``), and the
least time of each is kept (a shared machine drifts by tens of percent over minutes).

Per setting it prints one JSON row: the solver's time per iteration on a fixed crowded problem
(10 neighbours, 3 waypoints, a fixed number of iterations: the same work in both), and per
scene of bench/suite.py the filter's ms per drone per control step, the mean iterations per
drone-step and whether the certificate passed. The flights differ a little between the
settings (a different kernel rounds differently and a dense crossing is chaotic), so compare
the time per iteration first. Then a summary row: the ratios, today's over XLA's defaults.

    .venv/bin/python bench/xla_loops.py
    .venv/bin/python bench/xla_loops.py --scenes mirror64 mirror196 --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SETTINGS = {"swarmgpt": {}, "xla_defaults": {"SWARMGPT_XLA_DEFAULTS": "1"}}


def solve_iteration_us(iterations: tuple[int, int] = (10, 410), repeats: int = 7) -> float:
    """µs per solver iteration on a crowded synthetic problem, from the difference of two fixed
    iteration counts (the solve's fixed work cancels)."""
    import dataclasses

    import jax
    import jax.numpy as jnp
    import numpy as np

    from swarmgpt.config import SwarmConfig, arena_for
    from swarmgpt.safety import scenes
    from swarmgpt.safety.problem import HorizonData, build_horizon, solver_settings
    from swarmgpt.safety.solver import DroneProblem, solve

    start = scenes.grid(16, 0.6, 1.2)
    settings = solver_settings(SwarmConfig(positions=start, arena=arena_for(start), radii=(0.125, 0.125, 0.3)))
    never_settles = dataclasses.replace(settings, tol_step=-1.0)
    data = HorizonData(*(jnp.asarray(a) for a in build_horizon(settings)))
    K, W, M = settings.horizon, settings.max_waypoints, settings.max_neighbours
    here = np.array([0.0, 0.0, 1.2])
    x0 = np.stack([here, np.zeros(3)], axis=1)
    pin = np.concatenate([here[:, None], np.zeros((3, 2))], axis=1)
    track = np.linspace(here, here + [2.0, 0.0, 0.0], K).T
    wp_rows = np.zeros((W, K + 1))
    wp_rows[np.arange(W), [20, 30, 40]] = 1.0
    # Ten neighbours flying head-on through the drone's path, side by side.
    neighbours = np.stack([np.linspace([1.0 + 0.3 * m, 0.2 * (m - 5), 1.2], [-1.0, 0.2 * (m - 5), 1.2], K + 1).T
                           for m in range(M)])
    problem = DroneProblem(*(jnp.asarray(a) for a in (
        x0, pin, track, wp_rows, track[:, [19, 29, 39]], np.ones(W, bool), np.zeros(W), neighbours,
        np.ones(M, bool), np.repeat(here[:, None], 11, axis=1))))
    run = jax.jit(lambda p, n: solve(data, p, never_settles, iterations=n).zeta)
    best = {}
    for n in iterations:
        run(problem, n).block_until_ready()
        best[n] = min(_timed(lambda: run(problem, n).block_until_ready()) for _ in range(repeats))
    return 1e6 * (best[iterations[1]] - best[iterations[0]]) / (iterations[1] - iterations[0])


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def child(scenes: list[str]) -> dict:
    """One setting's measurements, in this process."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import suite

    import swarmgpt

    row = {"xla_flags": os.environ.get("XLA_FLAGS", ""), "solve_us_per_iteration": round(solve_iteration_us(), 2)}
    builders = {name: build for name, _, build in suite.scene_list([10, 50, 200, 225], [0])}
    code = suite.Code("today", swarmgpt)
    radii = suite.ENVELOPES["default"]
    for name in scenes:
        reference = builders[name](radii)
        trajectories, wall = code.filter(reference, radii)
        measured = suite.measure(code, name, reference, "default", trajectories, wall)
        row[name] = {key: measured[key] for key in ("ms_per_drone_step", "iterations_mean", "certified", "safe_to_fly")}
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="*", default=["mirror64", "mirror169"],
                        help="bench/suite.py scenes, at the default envelope")
    parser.add_argument("--repeat", type=int, default=1, help="child runs per setting, taking turns")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.scenes)))
        return

    best: dict[str, dict] = {}
    for _ in range(args.repeat):
        for label, extra in SETTINGS.items():
            env = {key: value for key, value in os.environ.items() if key not in ("XLA_FLAGS", "SWARMGPT_XLA_DEFAULTS")}
            out = subprocess.run([sys.executable, __file__, "--child", "--scenes", *args.scenes],
                                 env={**env, **extra}, capture_output=True, text=True, check=True)
            row = json.loads(out.stdout.strip().splitlines()[-1])
            kept = best.setdefault(label, row)
            kept["solve_us_per_iteration"] = min(kept["solve_us_per_iteration"], row["solve_us_per_iteration"])
            for name in args.scenes:
                if row[name]["ms_per_drone_step"] < kept[name]["ms_per_drone_step"]:
                    kept[name] = row[name]
    for label, row in best.items():
        print(json.dumps({"setting": label, **row}))
    today, defaults = best["swarmgpt"], best["xla_defaults"]
    summary = {"solve_us_per_iteration": round(today["solve_us_per_iteration"] / defaults["solve_us_per_iteration"], 3)}
    summary.update({f"{name}_ms_per_drone_step": round(today[name]["ms_per_drone_step"] / defaults[name]["ms_per_drone_step"], 3)
                    for name in args.scenes})
    print(json.dumps({"summary": "swarmgpt / xla_defaults", **summary}))


if __name__ == "__main__":
    main()
