"""Benchmark of the safety filter on dense crossings: random waypoint plans and tight swaps.

Each variant is filtered and judged by the independent certificate. Random plans are
``shuffled_slots(20, n_moves=3, spacing=0.9, height=1.0, move_time, hold=1.0, seed)``; tight
swaps are antipodal swaps on a circle at 1.2 m (``n`` drones, diameter, move time). Prints one
JSON object: per variant whether it is certified, the violation counts per kind, the worst
waypoint miss, the minimum scaled distance, the maximum thrust, the mean deviation from the
reference, the convergence and fallback rates and the filter's wall time (after a compile run on
a short show of the same swarm size), and a summary (certified count per family).

Every variant runs twice in the same process: with the configuration's defaults and with a
baseline (``--baseline-iterations``, default 200: the solver cap before it was raised to 600), so
the summary compares the two side by side.

    python bench/crossings.py              # seeds 0–7 × move time 6 s and 8 s, and the swaps
    python bench/crossings.py --quick      # seeds 0–3
    python bench/crossings.py --seeds 2 5 --move-times 6   # a subset
    python bench/crossings.py --baseline-iterations 0      # no baseline
    python bench/crossings.py --crowds --seeds --no-swaps --baseline-iterations 0   # crowds only

With ``--crowds`` it also runs swaps of 16 and 20 drones through one point, beyond the default
neighbour limit of 10, as configured and with every other drone a neighbour (``all_neighbours``).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time

os.environ.setdefault("SCIPY_ARRAY_API", "1")

import jax  # noqa: E402
import numpy as np  # noqa: E402

from swarmgpt.config import SwarmConfig, arena_for  # noqa: E402
from swarmgpt.safety import certify, filter_reference  # noqa: E402
from swarmgpt.safety import scenes  # noqa: E402
from swarmgpt.safety.hints import crowding_hints  # noqa: E402

N_RANDOM = 20
#: (drones, diameter m, move time s) of the tight antipodal swaps.
SWAPS = ((6, 3.0, 4.0), (10, 4.0, 5.0), (10, 4.0, 6.0), (10, 4.0, 8.0))
SWAP_HEIGHT = 1.2  # m
#: (drones, diameter m, move time s) of crowd swaps: more drones through one point than the
#: default neighbour limit (10), run as configured and with every other drone a neighbour.
CROWDS = ((16, 4.0, 6.0), (20, 5.0, 8.0))


def _config(reference, **filter_overrides) -> SwarmConfig:
    """The grown-arena configuration for ``reference``, with ``[filter]`` settings overridden."""
    start = np.asarray(reference.pos[:, 0], dtype=float)
    return SwarmConfig(positions=start, arena=arena_for(start)).with_filter(**filter_overrides)


def _compiled(n: int, overrides: dict, seen: set) -> None:
    """Compile the filter for ``n`` drones once per setting, on a 1 s hover, so wall times exclude it."""
    key = (n, tuple(sorted(overrides.items())))
    if key in seen:
        return
    start = scenes.grid(n, 0.9, 1.0)
    hover = scenes.reference_from_waypoints(np.array([0.0, 1.0]), np.stack([start, start], axis=1))
    filter_reference(hover, _config(hover, **overrides))
    seen.add(key)


def run_variant(name: str, reference, seen: set, label: str = "default", **overrides) -> dict:
    """Filter and certify ``reference`` with the ``[filter]`` ``overrides``; one JSON row."""
    config = _config(reference, **overrides)
    _compiled(config.n_drones, overrides, seen)
    t0 = time.perf_counter()
    trajectories = filter_reference(reference, config)
    wall = time.perf_counter() - t0
    report = certify(trajectories, config, reference)
    kinds = collections.Counter(v.kind for v in report.violations)
    return {
        "variant": name, "settings": label, "max_iterations": config.filter.max_iterations,
        "max_neighbours": config.filter.max_neighbours,
        "n_drones": config.n_drones, "show_s": float(reference.duration),
        "certified": report.safe, "violations": report.violation_count,
        "violations_listed_by_kind": dict(sorted(kinds.items())),
        "max_waypoint_error_m": round(report.max_waypoint_error_m, 4),
        "min_scaled_distance": round(report.min_scaled_distance, 4),
        "max_thrust_mps2": round(report.max_thrust_mps2, 3),
        "max_speed_mps": round(report.max_speed_mps, 3),
        "mean_deviation_m": round(report.mean_deviation_m, 4),
        "converged_rate": round(float(trajectories.converged.mean()), 4),
        "fallback_rate": round(float((trajectories.fallback > 0).mean()), 4),
        "iterations_mean": round(float(trajectories.iterations.mean()), 2),
        "filter_wall_s": round(wall, 3),
        "per_drone_step_ms": round(1e3 * wall / (trajectories.iterations.size), 4),
        "crowded_rate": round(float(trajectories.crowded.mean()), 4),
        "crowding_hints": len(crowding_hints(trajectories, report, config)),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="seeds 0–3 only")
    parser.add_argument("--seeds", type=int, nargs="*", default=None, help="random-plan seeds")
    parser.add_argument("--move-times", type=float, nargs="*", default=[6.0, 8.0], help="random-plan move times, s")
    parser.add_argument("--no-swaps", action="store_true", help="skip the tight antipodal swaps")
    parser.add_argument("--baseline-iterations", type=int, default=200,
                        help="solver iteration cap of the baseline run (0: no baseline)")
    parser.add_argument("--crowds", action="store_true",
                        help="also the crowd swaps (16 and 20 drones), with the default and with all neighbours")
    args = parser.parse_args(argv)
    seeds = args.seeds if args.seeds is not None else list(range(4 if args.quick else 8))
    out = {"bench": "safety_filter_dense_crossings", "jax_backend": jax.default_backend(),
           "cpu_count": os.cpu_count(), "results": []}
    seen: set = set()
    variants = [(f"random seed={s} move={m:g}s",
                 lambda s=s, m=m: scenes.shuffled_slots(N_RANDOM, n_moves=3, spacing=0.9, height=1.0,
                                                        move_time=m, hold=1.0, seed=s))
                for m in args.move_times for s in seeds]
    if not args.no_swaps:
        variants += [(f"swap n={n} d={d:g}m move={m:g}s",
                      lambda n=n, d=d, m=m: scenes.antipodal_swap(n, d / 2, SWAP_HEIGHT, m))
                     for n, d, m in SWAPS]
    baseline = [("baseline", {"max_iterations": args.baseline_iterations})] if args.baseline_iterations else []
    runs = [(name, make, [("default", {})] + baseline) for name, make in variants]
    if args.crowds:
        runs += [(f"crowd n={n} d={d:g}m move={m:g}s",
                  lambda n=n, d=d, m=m: scenes.antipodal_swap(n, d / 2, SWAP_HEIGHT, m),
                  [("default", {}), ("all_neighbours", {"max_neighbours": n - 1})])
                 for n, d, m in CROWDS]
    for name, make, settings in runs:
        reference = make()
        for label, overrides in settings:
            out["results"].append(run_variant(name, reference, seen, label, **overrides))
            print(json.dumps(out["results"][-1]), file=sys.stderr, flush=True)
    out["summary"] = {}
    for row in out["results"]:
        family = row["variant"].split()[0]
        entry = out["summary"].setdefault(row["settings"], {}).setdefault(
            family, {"certified": 0, "of": 0, "collisions_listed": 0, "filter_wall_s": 0.0})
        entry["certified"] += row["certified"]
        entry["of"] += 1
        entry["collisions_listed"] += row["violations_listed_by_kind"].get("collision", 0)
        entry["filter_wall_s"] = round(entry["filter_wall_s"] + row["filter_wall_s"], 2)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
