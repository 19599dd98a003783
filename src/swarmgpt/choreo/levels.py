"""The values a decision answer may give each parameter: a few candidates per parameter, kept
only when they are flyable from where the drones are.

A 135M-parameter model cannot reason about metres per second; under a grammar it can still pick
well among values that all fly. Each candidate is tried with the primitive's other parameters at
their example values, from the drones' current positions over the part's duration; it stays when
the implied peak speed and acceleration are within the limits and the path stays in the room.
Combinations can still fail; those go back to the model as problems like any other.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.motion import PrimitiveFailure

#: Evenly spaced candidates over a parameter's range, besides multiples of its example value.
SPREAD = 7
EXAMPLE_FACTORS = (0.5, 1.0, 1.5, 2.0)
MAX_LEVELS = 6
#: A motion whose drones all stay slower than this does not move, m/s.
STILL = 1e-3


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


def _flies(primitive: Any, values: Mapping[str, Any], start: np.ndarray, duration: float,
           config: SwarmConfig) -> bool:
    """Whether these values fly (limits, room); a motion must also move (a turn of 0 degrees
    is a hold under another name)."""
    try:
        limits = primitive.implied_limits(start, duration, values, config)
    except PrimitiveFailure:
        return False
    if primitive.kind == "motion" and limits.peak_speed.max() < STILL:
        return False
    return bool(np.all(limits.peak_speed <= config.limits.v_max)
                and np.all(limits.peak_acceleration <= config.limits.a_max)
                and np.all(limits.low >= config.flight_arena.lo) and np.all(limits.high <= config.flight_arena.hi))


def _thin(values: list[Any], keep: int) -> list[Any]:
    if len(values) <= keep:
        return values
    picks = np.unique(np.linspace(0, len(values) - 1, keep).round().astype(int))
    return [values[i] for i in picks]


def feasible_levels(primitive: Any, start: np.ndarray, duration: float,
                    config: SwarmConfig) -> dict[str, list[Any]] | None:
    """Per parameter, the values that fly when the others keep their example values.

    Args:
        start: the drones' positions at the part's start, shape (n, 3), m.
        duration: the part's length, s.

    Returns:
        {parameter name: values}, or None when some parameter has no flyable value.
    """
    base = _base_values(primitive)
    if not _flies(primitive, base, start, duration, config) and not primitive.params:
        return None
    levels: dict[str, list[Any]] = {}
    for param in primitive.params:
        ok = [v for v in candidates(param, base[param.name])
              if _flies(primitive, {**base, param.name: v}, start, duration, config)]
        if not ok:
            return None
        levels[param.name] = _thin(ok, MAX_LEVELS) if param.kind in ("int", "float") else ok
    return levels
