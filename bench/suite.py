"""The crossing suite: the crossings people design, filtered by today's code and a baseline.

Scenes (each at a small pairwise envelope, 0.15 m side by side and 0.36 m vertically, and at the
default one, 0.25 / 0.6 m):

- ``cross8``: 8 drones on a 1.4 m circle cross to the opposite side in 3 s and back;
- ``point12``: 12 drones on a 3 m circle swap through its centre in 4 s;
- ``mirror16/64/144/169/196/225``: a grid at 0.6 m mirrored left-right (every column pair
  head-on; 196, a 14 × 14 grid, is the 200-drone case of the cost target; at 0.25 m, 169 and 225
  were not safe to fly before backups, dff7ce4: drones stuck in the crowd left the arena, or
  collided; 225 runs only with ``--sizes`` 225 or more);
- ``formations10/50/200``: one show through every registry formation (circle, star, cone, line,
  grid, layers, sphere, back to the circle), drones assigned to targets as the motion stage does,
  each formation at least 0.5 m above the floor;
- ``random0…``: random waypoint plans (:func:`swarmgpt.safety.scenes.shuffled_slots`, 20 drones);
- ``spin200``: a 200-drone grid turning faster than the speed limit allows (the reference itself
  breaks the limit: the target is no collision and no broken limit, only named late beats).

Per scene, envelope and code revision it prints one JSON row: certified (safe to fly and on the
beat), safe to fly, the violation counts, minimum scaled distance, maximum speed, worst beat
miss (and the mean and 95th percentile of the flown distance from every enforced beat), the worst
inter-knot overshoot of speed (dense flown speed above the larger of its two knot
speeds) and of separation (dense scaled distance below the smaller of its two knot values),
share of solves on a fallback (and of those where the drone kept its previous plan because no
attempt kept every limit where it was about to be flown, and where it followed its backup because
no plan's backup could be shown clear), the filter's wall time (after a compile run of the same swarm
size and settings; with ``--repeat`` the least of that many runs, the codes taking turns, as the
timing on a shared machine drifts by tens of percent over minutes) and ms per drone per control
step. The certificate is today's for both. With ``--budgets`` every scene is filtered once per
budget of iterations per solve: dense crossings are chaotic (a change in rounding or in one
iteration count grows about fourfold per step), so one run certified or late is one draw, and the
share over nearby budgets is the figure to compare.

    python bench/suite.py                                # everything, baseline 494b356
    python bench/suite.py --scenes cross8 mirror64 --envelopes default
    python bench/suite.py --sizes 10 50 --baseline none  # today's code only, no 200-drone scenes
    python bench/suite.py --scenes mirror196 --repeat 3  # the timing the least of 3 runs
    python bench/suite.py --scenes mirror144 mirror169 --envelopes default --budgets 570 600 630
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import sys
import time

os.environ.setdefault("SCIPY_ARRAY_API", "1")

import jax  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from baseline import load_baseline  # noqa: E402

import swarmgpt  # noqa: E402
from swarmgpt.config import SwarmConfig, arena_for  # noqa: E402
from swarmgpt.motion import formations  # noqa: E402
from swarmgpt.motion.registry import REGISTRY  # noqa: E402
from swarmgpt.motion.types import Reference  # noqa: E402
from swarmgpt.safety import Trajectories, certify  # noqa: E402
from swarmgpt.safety import scenes  # noqa: E402
from swarmgpt.safety.certify import beat_misses  # noqa: E402
from swarmgpt.safety.filter import BRAKING, KEPT_PREVIOUS  # noqa: E402

ENVELOPES = {"small": (0.075, 0.075, 0.18), "default": (0.125, 0.125, 0.3)}
HEIGHT = 1.2  # m
MIN_FORMATION_HEIGHT = 0.5  # m, the lowest drone of a formation
SPACING = 0.6  # m, grids
#: Moves are given the time that keeps a minimum-jerk line (peak speed 1.875 d / T) at this
#: share of the speed limit, and at least the scene's own time.
MOVE_SPEED_SHARE = 0.8
FORMATION_CYCLE = ("form_circle", "form_star", "form_cone", "form_line", "form_grid", "form_layers",
                   "form_sphere", "form_circle")
SPIN_CORNER_SPEED = 2.2  # m/s at the corners of spin200 (the limit is 1.73)


def _move_time(start: np.ndarray, end: np.ndarray, at_least: float, v_max: float = 1.73) -> float:
    distance = float(np.linalg.norm(end - start, axis=1).max())
    return max(at_least, 1.875 * distance / (MOVE_SPEED_SHARE * v_max))


def _mirror(n: int) -> Reference:
    start = scenes.grid(n, SPACING, HEIGHT)
    end = start * np.array([-1.0, 1.0, 1.0])
    return scenes.transition(start, end, _move_time(start, end, 6.0))


def _formations(n: int, radii) -> Reference:
    """Hover, then fly through every formation of FORMATION_CYCLE in turn (assigned targets)."""
    config = SwarmConfig(positions=scenes.grid(n, SPACING, HEIGHT), arena=arena_for(scenes.grid(n, SPACING, HEIGHT)),
                         radii=radii)
    shapes = {"form_circle": formations.shape_circle, "form_star": formations.shape_star,
              "form_cone": formations.shape_cone, "form_line": formations.shape_line,
              "form_grid": formations.shape_grid, "form_layers": formations.shape_layers,
              "form_sphere": formations.shape_sphere}
    points = []
    for name in FORMATION_CYCLE:
        primitive = REGISTRY[name]
        target = shapes[name](n, primitive.resolve(dict(primitive.example)), config)
        # Lifted clear of the floor where it would reach below (a 200-drone sphere is 4.9 m tall):
        # the motion stage refuses such a formation, the filter could only miss its beats.
        target = target + [0.0, 0.0, max(0.0, MIN_FORMATION_HEIGHT - float(target[:, 2].min()))]
        points.append(target if not points else formations.assign(points[-1], target))
    times, plan = [0.0, 1.0], [points[0], points[0]]
    for previous, target in zip(points, points[1:]):
        arrival = times[-1] + _move_time(previous, target, 3.0)
        times += [arrival, arrival + 1.0]
        plan += [target, target]
    return scenes.reference_from_waypoints(np.array(times), np.stack(plan, axis=1))


def _spin(n: int) -> Reference:
    corner = float(np.linalg.norm(scenes.grid(n, 0.7, HEIGHT)[:, :2], axis=1).max())
    duration = 8.0
    return scenes.rotating_grid(n, 0.7, HEIGHT, turns=SPIN_CORNER_SPEED / corner * duration / (2 * np.pi),
                                duration=duration)


def scene_list(sizes: list[int], seeds: list[int]) -> list[tuple[str, int, object]]:
    """(name, swarm size, builder radii ↦ Reference)."""
    out = [("cross8", 8, lambda r: scenes.antipodal_swap(8, 0.7, HEIGHT, 3.0)),
           ("point12", 12, lambda r: scenes.antipodal_swap(12, 1.5, HEIGHT, 4.0))]
    out += [(f"mirror{n}", n, lambda r, n=n: _mirror(n)) for n in (16, 64, 144, 169, 196, 225)]
    out += [(f"formations{n}", n, lambda r, n=n: _formations(n, r)) for n in (10, 50, 200)]
    out += [(f"random{s}", 20, lambda r, s=s: scenes.shuffled_slots(20, 3, 0.9, 1.0, 6.0, 1.0, s)) for s in seeds]
    out.append(("spin200", 200, lambda r: _spin(200)))
    return [row for row in out if row[1] <= max(sizes) or row[1] in sizes]


def inter_knot_overshoot(trajectories: Trajectories, theta: np.ndarray) -> tuple[float, float]:
    """Worst dense excess between knots: speed above the larger of the two knot speeds (m/s) and
    scaled distance below the smaller of the two knot values (for pairs within 3 Θ at a knot)."""
    per_step = int(round(trajectories.rate_hz / trajectories.control_rate_hz))
    pos, vel = trajectories.pos, trajectories.vel
    n_int = (pos.shape[1] - 1) // per_step
    span = n_int * per_step + 1
    speed = np.linalg.norm(vel[:, :span], axis=-1)
    knots = speed[:, ::per_step]
    inside = speed[:, :-1].reshape(speed.shape[0], n_int, per_step).max(axis=2)
    speed_over = float((inside - np.maximum(knots[:, :-1], knots[:, 1:])).max())
    scaled = pos[:, :span] / theta
    pairs = set()
    for k in range(0, span, per_step):
        pairs |= cKDTree(scaled[:, k]).query_pairs(3.0)
    if not pairs:
        return speed_over, 0.0
    i, j = np.array(sorted(pairs)).T
    worst = 0.0
    for chunk in range(0, i.size, 2000):
        a, b = i[chunk:chunk + 2000], j[chunk:chunk + 2000]
        d = np.linalg.norm(scaled[a] - scaled[b], axis=-1)  # (P, span)
        at_knots = d[:, ::per_step]
        dense = d[:, :-1].reshape(d.shape[0], n_int, per_step).min(axis=2)
        worst = max(worst, float((np.minimum(at_knots[:, :-1], at_knots[:, 1:]) - dense).max()))
    return speed_over, worst


def _convert(value, cls):
    """``value`` (a dataclass of another revision) as ``cls``, field by field."""
    fields = {f.name for f in dataclasses.fields(value)}
    return cls(**{f.name: getattr(value, f.name) for f in dataclasses.fields(cls) if f.name in fields})


class Code:
    """One revision of the package: today's (``package`` = swarmgpt) or a baseline."""

    def __init__(self, label: str, package):
        self.label, self.package, self.compiled = label, package, set()

    def config(self, reference: Reference, radii, budget: int | None = None) -> object:
        """The scene's swarm at the envelope ``radii``, with ``budget`` iterations per solve
        (default: the configuration's)."""
        cfg = self.package.config
        start = np.asarray(reference.pos[:, 0], dtype=float)
        arena = arena_for(np.concatenate([start, reference.waypoint_pos.reshape(-1, 3)]))
        config = cfg.SwarmConfig(positions=start, arena=cfg.Arena(arena.min, arena.max), radii=tuple(radii))
        if budget is None:
            return config
        return dataclasses.replace(config, filter=dataclasses.replace(config.filter, max_iterations=budget))

    def filter(self, reference: Reference, radii, budget: int | None = None) -> tuple[Trajectories, float]:
        ref = _convert(reference, self.package.motion.types.Reference)
        config = self.config(reference, radii, budget)
        key = (reference.n_drones, tuple(radii), budget)
        if key not in self.compiled:
            start = np.asarray(reference.pos[:, 0], dtype=float)
            hover = scenes.reference_from_waypoints(np.array([0.0, 1.0]), np.stack([start, start], axis=1))
            self.package.safety.filter_reference(_convert(hover, self.package.motion.types.Reference), config)
            self.compiled.add(key)
        t0 = time.perf_counter()
        trajectories = self.package.safety.filter_reference(ref, config)
        wall = time.perf_counter() - t0
        return _convert(trajectories, Trajectories), wall


def measure(code: Code, name: str, reference: Reference, envelope: str, trajectories: Trajectories,
            wall: float) -> dict:
    """The row of ``trajectories``, which ``code`` filtered from ``reference`` in ``wall`` seconds."""
    radii = ENVELOPES[envelope]
    start = np.asarray(reference.pos[:, 0], dtype=float)
    arena = arena_for(np.concatenate([start, reference.waypoint_pos.reshape(-1, 3)]))
    config = SwarmConfig(positions=start, arena=arena, radii=radii)
    report = certify(trajectories, config, reference)
    speed_over, separation_over = inter_knot_overshoot(trajectories, config.theta)
    ref_speed = float(np.linalg.norm(np.diff(reference.pos, axis=1), axis=-1).max() * reference.rate_hz)
    enforced = np.asarray(reference.waypoint_mask, dtype=bool)
    misses = beat_misses(trajectories.t, trajectories.pos, reference)[enforced]
    return {
        "scene": name, "envelope": envelope, "code": code.label, "n_drones": reference.n_drones,
        "show_s": round(float(reference.duration), 3), "reference_max_speed_mps": round(ref_speed, 3),
        "certified": report.certified, "safe_to_fly": report.safe, "on_beat": report.on_beat,
        "counts": dict(sorted(report.counts.items())),
        "min_scaled_distance": round(report.min_scaled_distance, 4),
        "max_speed_mps": round(report.max_speed_mps, 4),
        "max_thrust_mps2": round(report.max_thrust_mps2, 3),
        "max_waypoint_error_m": round(report.max_waypoint_error_m, 4),
        "mean_beat_miss_m": round(float(misses.mean()), 4) if misses.size else 0.0,
        "p95_beat_miss_m": round(float(np.percentile(misses, 95)), 4) if misses.size else 0.0,
        "speed_overshoot_between_knots_mps": round(speed_over, 4),
        "separation_overshoot_between_knots": round(separation_over, 4),
        "fallback_share": round(float((trajectories.fallback > 0).mean()), 4),
        "kept_previous_share": round(float((trajectories.fallback == KEPT_PREVIOUS).mean()), 4),
        "braking_share": round(float((trajectories.fallback == BRAKING).mean()), 4),
        "converged_share": round(float(trajectories.converged.mean()), 4),
        "iterations_mean": round(float(trajectories.iterations.mean()), 1),
        "filter_wall_s": round(wall, 2),
        "ms_per_drone_step": round(1e3 * wall / trajectories.iterations.size, 4),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="*", default=None, help="scene names (default: all)")
    parser.add_argument("--sizes", type=int, nargs="*", default=[10, 50, 200],
                        help="largest swarm size run is the largest given")
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2], help="random-plan seeds")
    parser.add_argument("--envelopes", nargs="*", default=list(ENVELOPES), choices=list(ENVELOPES))
    parser.add_argument("--baseline", default="494b356", help="git revision to compare with, or 'none'")
    parser.add_argument("--repeat", type=int, default=1,
                        help="filter runs per scene, envelope and code, in turns; the timing is the least")
    parser.add_argument("--budgets", type=int, nargs="*", default=None,
                        help="iterations per solve, one run each (default: the configuration's, 600); a "
                             "dense crossing is chaotic, so the share certified over nearby budgets "
                             "(570 600 630) says more than one run")
    args = parser.parse_args(argv)
    repeat = max(1, args.repeat)
    codes = [Code("today", swarmgpt)]
    if args.baseline != "none":
        codes.append(Code(f"baseline {args.baseline}", load_baseline(args.baseline)))
    out = {"bench": "safety_crossing_suite", "jax_backend": jax.default_backend(), "cpu_count": os.cpu_count(),
           "repeat": repeat,
           "results": []}
    for name, _, build in scene_list(args.sizes, args.seeds):
        if args.scenes and name not in args.scenes:
            continue
        for envelope, budget in itertools.product(args.envelopes, args.budgets or [None]):
            reference = build(ENVELOPES[envelope])
            runs = {code.label: [] for code in codes}
            for _ in range(repeat):
                for code in codes:
                    runs[code.label].append(code.filter(reference, ENVELOPES[envelope], budget))
            for code in codes:
                trajectories = runs[code.label][0][0]
                row = measure(code, name, reference, envelope, trajectories,
                              min(wall for _, wall in runs[code.label]))
                row["max_iterations"] = budget or code.config(reference, ENVELOPES[envelope]).filter.max_iterations
                # The rows describe the first run; the filter is deterministic, which this checks.
                row["runs"] = len(runs[code.label])
                row["runs_identical"] = all(np.array_equal(t.pos, trajectories.pos) for t, _ in runs[code.label])
                out["results"].append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
            # Compiled filters of earlier scenes are not reused (the key is the swarm size and
            # envelope); kept, they piled up until the whole suite ran out of memory maps, and
            # the last scenes ran up to 2x slower than alone.
            jax.clear_caches()
            for code in codes:
                code.compiled.clear()
    summary: dict = {}
    for row in out["results"]:
        entry = summary.setdefault(f"{row['code']} / {row['envelope']}", {"certified": 0, "safe_to_fly": 0, "of": 0})
        entry["certified"] += row["certified"]
        entry["safe_to_fly"] += row["safe_to_fly"]
        entry["of"] += 1
    out["summary"] = summary
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
