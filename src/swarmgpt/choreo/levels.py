"""The options a decision answer may choose from: primitives with all their parameter values,
kept only when they fly from where the drones are, each with its measured effect.

A 135M-parameter model cannot reason about metres per second; under a grammar it can still pick
well among options that all fly and all satisfy the brief. Each primitive is tried at its
example values and with one parameter at a time moved over its candidates, from the drones'
current positions over the part's duration; an option stays when its peak speed and
acceleration are within the limits and its path stays in the room. Its measures
(:mod:`swarmgpt.choreo.measures`) let the designer offer only what the brief asks.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarmgpt.choreo.measures import Measures, measure
from swarmgpt.config import SwarmConfig
from swarmgpt.motion import PrimitiveFailure, leaves_room
from swarmgpt.motion.path import path_limits
from swarmgpt.motion.timeline import flown_path, paced

#: Evenly spaced candidates over a parameter's range, besides multiples of its example value.
SPREAD = 7
EXAMPLE_FACTORS = (0.5, 1.0, 1.5, 2.0)
#: A motion whose drones all stay slower than this does not move, m/s.
STILL = 1e-3
#: Options are sampled this often (Hz), with at least / at most this many samples.
OPTION_SAMPLE_RATE = 8.0
MIN_OPTION_SAMPLES, MAX_OPTION_SAMPLES = 33, 129
#: Share of the speed and acceleration limits an option keeps free (the coarse sampling can
#: miss a peak by about this much; the validator checks the chosen option at 100 Hz).
LIMIT_MARGIN = 0.03
#: Values tried per parameter with the others at their example values.
SINGLES = 6
#: Drones an option is screened on (see :func:`screened`).
SCREEN_DRONES = 30
#: Shares of the parameter ranges tried with every numeric parameter at once (see _scaled).
SCALED = (0.25, 0.4, 0.55, 0.7, 0.85)


def decision_primitives(registry: Mapping[str, Any]) -> list[str]:
    """Primitives a decision can apply to the whole swarm: any number of drones, and only
    parameters that a short list of values can express."""
    return [name for name, p in registry.items()
            if p.drone_count is None and all(q.kind != "points" for q in p.params)]


def _base_values(primitive: Any) -> dict[str, Any]:
    values = dict(primitive.resolve(primitive.example))
    for param in primitive.params:
        if values.get(param.name) is None:  # required, no example: the middle of its range
            values[param.name] = (param.choices[0] if param.kind == "enum" else
                                  False if param.kind == "bool" else
                                  _round(param, (param.minimum + param.maximum) / 2))
    return values


def _round(param: Any, value: float) -> float | int:
    return int(round(value)) if param.kind == "int" else round(float(value), 2)


def candidates(param: Any, example: Any) -> list[Any]:
    """Candidate values of one parameter, in increasing order."""
    if param.kind == "enum":
        return list(param.choices)
    if param.kind == "bool":
        return [False, True]
    lo, hi = float(param.minimum), float(param.maximum)
    values = set(np.linspace(lo, hi, SPREAD).tolist())
    for anchor in (example, param.default):
        if isinstance(anchor, (int, float)) and not isinstance(anchor, bool):
            values.update(anchor * f for f in EXAMPLE_FACTORS)
    return sorted({_round(param, min(hi, max(lo, v))) for v in values})


def _thin(values: list[Any], keep: int) -> list[Any]:
    """At most ``keep`` of ``values``, evenly spread, the ends kept."""
    if len(values) <= keep:
        return values
    return [values[i] for i in np.unique(np.linspace(0, len(values) - 1, keep).round().astype(int))]


def _scaled(primitive: Any, base: Mapping[str, Any], share: float) -> dict[str, Any]:
    """Every numeric parameter at ``share`` of the way from its smallest magnitude to its
    largest (signed ranges: towards the positive end): the big-and-fast corner of the
    parameter space that one-at-a-time variations never reach."""
    values = dict(base)
    for param in primitive.params:
        if param.kind not in ("int", "float") or param.arena_axis:
            continue
        lo = 0.0 if param.minimum < 0 < param.maximum else float(param.minimum)
        values[param.name] = _round(param, lo + share * (float(param.maximum) - lo))
    return values


@dataclasses.dataclass(frozen=True, eq=False)
class Option:
    """One flyable choice for a part: a primitive with all its parameter values, and what it
    does from the part's start (measured on its path).

    Attributes:
        measures: :class:`~swarmgpt.choreo.measures.Measures` of the path.
        end: where the drones are when it ends, shape (n, 3), m.
    """

    primitive: str
    params: dict[str, Any]
    measures: Measures
    end: np.ndarray


def _samples(duration: float) -> int:
    return int(np.clip(np.ceil(duration * OPTION_SAMPLE_RATE), MIN_OPTION_SAMPLES, MAX_OPTION_SAMPLES))


def screened(pos: np.ndarray, keep: int = SCREEN_DRONES) -> np.ndarray:
    """The drones an option is screened on, at most ``keep`` of them: those that travel
    farthest and those farthest from the centre (the fastest in a turn), then an even spread
    of the rest. The cost of choosing options then stays the same for every swarm size.

    Args:
        pos: the option's path, shape (n, T, 3), m.

    Returns:
        drone indices, shape (≤ keep,).
    """
    n = pos.shape[0]
    if n <= keep:
        return np.arange(n)
    travel = np.linalg.norm(pos[:, -1] - pos[:, 0], axis=-1) + np.linalg.norm(pos[:, pos.shape[1] // 2] - pos[:, 0], axis=-1)
    reach = np.linalg.norm(pos[:, 0] - pos[:, 0].mean(axis=0), axis=-1)
    third = keep // 3
    chosen = {*np.argsort(travel)[-third:].tolist(), *np.argsort(reach)[-third:].tolist()}
    chosen.update(np.linspace(0, n - 1, keep - len(chosen)).round().astype(int).tolist())
    return np.array(sorted(chosen))[:keep]


def evaluate(primitive: Any, values: Mapping[str, Any], start: np.ndarray, duration: float,
             config: SwarmConfig) -> Option | None:
    """The option of these values, or None when they do not fly (limits with
    :data:`LIMIT_MARGIN` to spare, room) or a motion does not move.

    Sampled at :data:`OPTION_SAMPLE_RATE` on at most :data:`SCREEN_DRONES` drones (the room on
    all of them), not at the validator's 100 Hz on every drone: a screen whose cost does not
    grow with the swarm; the validator still checks the chosen option densely on all drones.
    """
    try:
        # as the show flies it where it keeps the limits (the exact check is flies_exactly's)
        path = paced(primitive, primitive.plan(start, duration, values, config))
    except PrimitiveFailure:
        return None
    # One evaluation and differences between samples (not the path's central differences,
    # three evaluations): a screen, the validator checks the chosen option exactly.
    t = np.linspace(0.0, duration, _samples(duration))
    pos = path.position(t)
    room = config.flight_arena
    if np.any(pos.min(axis=(0, 1)) < room.lo) or np.any(pos.max(axis=(0, 1)) > room.hi):
        return None
    end = pos[:, -1]  # every drone's: what a refinement compares with the current design's end
    if not leaves_room(end, config.theta):
        return None
    pos = pos[screened(pos)]
    vel = np.gradient(pos, t, axis=1)
    acc = np.gradient(vel, t, axis=1)
    speed = np.linalg.norm(vel, axis=-1)
    if primitive.kind == "motion" and speed.max() < STILL:
        return None
    flies = (speed.max() <= config.limits.v_max * (1 - LIMIT_MARGIN)
             and np.linalg.norm(acc, axis=-1).max() <= config.limits.a_max * (1 - LIMIT_MARGIN))
    if not flies:
        return None
    return Option(primitive.name, dict(values), measure(pos, vel), end)


def flies_exactly(primitive: Any, values: Mapping[str, Any], start: np.ndarray, duration: float,
                  config: SwarmConfig) -> bool:
    """The validator's check of one option: limits at 100 Hz on every drone, the room, and room
    between the drones at its end."""
    try:
        path = flown_path(primitive, start, duration, values, config)
    except PrimitiveFailure:
        return False
    limits = path_limits(path)
    room = config.flight_arena
    return bool(np.all(limits.peak_speed <= config.limits.v_max) and np.all(limits.peak_acceleration <= config.limits.a_max)
                and np.all(limits.low >= room.lo) and np.all(limits.high <= room.hi)
                and leaves_room(path.end(), config.theta))


def part_options(registry: Mapping[str, Any], names: Sequence[str], start: np.ndarray,
                 duration: float, config: SwarmConfig) -> list[Option]:
    """Every flyable option of the primitives ``names`` for a part: each primitive at its
    example values, and with one parameter at a time moved to each of its candidates.

    Args:
        start: the drones' positions at the part's start, shape (n, 3), m.
        duration: the part's length, s.
    """
    out = []
    for name in names:
        primitive = registry[name]
        base = _base_values(primitive)
        tried: list[dict[str, Any]] = []
        singles = [{**base, p.name: v} for p in primitive.params
                   for v in _thin(candidates(p, base[p.name]), SINGLES) if v != base[p.name]]
        for values in [base, *singles, *(_scaled(primitive, base, q) for q in SCALED)]:
            if values in tried:
                continue
            tried.append(values)
            option = evaluate(primitive, values, start, duration, config)
            if option is not None:
                out.append(option)
    return out
