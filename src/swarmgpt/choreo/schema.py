"""JSON Schemas for the model's answers, generated from the primitive registry.

One schema serves three purposes: the OpenAI-style ``response_format``, the grammar of a local
model (llama.cpp turns JSON Schema into GBNF) and the validator of every answer. Three answer
shapes, each for one part of the song (a run of beats):

* **actions** — a list of primitive actions, a union keyed on the primitive's name, each branch
  with its own ``params`` object and ranges (for capable models);
* **decision** — one primitive for the whole part with one of a few listed parameter sets, each
  flyable and within the brief (for small models: the grammar leaves nothing to get wrong);
* **waypoints** — one ``[x, y, z]`` per drone at each listed beat, in integer centimetres.

Actions and waypoint answers start with a short ``reading`` (mood, major/minor, plan) before the
motion; a decision does not (its reading is written by the project from the brief and the music).

The model-facing unit of waypoints is the centimetre (integers: fewer tokens, no rounding
noise); :data:`CM_PER_M` converts at this boundary. Primitive parameters keep the units their
registry entry states.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

CM_PER_M = 100.0
READING_MAX_CHARS = 100

Registry = Mapping[str, Any]  # name -> Primitive (see swarmgpt.motion.registry)


def _reading() -> dict[str, Any]:
    return {"type": "string", "maxLength": READING_MAX_CHARS,
            "description": "mood, major/minor reading and plan, in a few words"}


def param_schema(param: Any) -> dict[str, Any]:
    """The schema of one registry parameter with its range (numbers: minimum/maximum)."""
    if param.kind == "enum":
        return {"enum": list(param.choices)}
    if param.kind == "bool":
        return {"type": "boolean"}
    if param.kind == "points":
        return {"type": "array", "minItems": 1, "items": {
            "type": "array", "minItems": 3, "maxItems": 3, "items": {"type": "number"}}}
    out: dict[str, Any] = {"type": "integer" if param.kind == "int" else "number"}
    if param.minimum is not None:
        out["minimum"] = _plain(param.minimum)
    if param.maximum is not None:
        out["maximum"] = _plain(param.maximum)
    return out


def _plain(value: float) -> float | int:
    """720.0 -> 720: the model reads limits as it would write them."""
    return int(value) if float(value).is_integer() else value


def _params_object(properties: dict[str, Any], required: Iterable[str]) -> dict[str, Any]:
    return {"type": "object", "properties": properties, "required": list(required),
            "additionalProperties": False}


def drones_schema(n_drones: int) -> dict[str, Any]:
    """``"all"`` or a list of distinct drone indices."""
    return {"anyOf": [{"const": "all"},
                      {"type": "array", "minItems": 1, "maxItems": n_drones, "uniqueItems": True,
                       "items": {"type": "integer", "minimum": 0, "maximum": n_drones - 1}}]}


def action_branch(primitive: Any, n_drones: int, beats: Sequence[int]) -> dict[str, Any]:
    """The schema of one action using ``primitive``, starting and ending on ``beats``."""
    params = {p.name: param_schema(p) for p in primitive.params}
    beat = {"enum": [int(b) for b in beats]}
    return _params_object({
        "primitive": {"const": primitive.name},
        "drones": drones_schema(n_drones),
        "start_beat": beat,
        "end_beat": beat,
        "params": _params_object(params, ()),
    }, ("primitive", "drones", "start_beat", "end_beat", "params"))


def actions_schema(registry: Registry, n_drones: int, beats: Sequence[int],
                   max_actions: int = 16) -> dict[str, Any]:
    """An answer holding a list of actions for one part whose grid beats are ``beats``."""
    branches = [action_branch(p, n_drones, beats) for p in registry.values()]
    return _params_object({
        "reading": _reading(),
        "actions": {"type": "array", "minItems": 1, "maxItems": max_actions,
                    "items": {"anyOf": branches}},
    }, ("reading", "actions"))


def decision_schema(primitives: Sequence[str]) -> dict[str, Any]:
    """An answer choosing one primitive for a whole part: its name only. The designer offers
    one parameter set per primitive (flyable and within the brief, see
    :func:`swarmgpt.choreo.check.choose`) and fills it in, so the model writes about 8 tokens
    instead of about 40 (each one a forward pass of a small local model)."""
    return _params_object({"primitive": {"enum": list(primitives)}}, ("primitive",))


def waypoints_schema(n_drones: int, beats: Sequence[int], lower: np.ndarray,
                     upper: np.ndarray) -> dict[str, Any]:
    """An answer giving every drone's position (cm) at each of ``beats``.

    Args:
        lower, upper: the room's corners, shape (3,), m.
    """
    lo_cm = np.ceil(np.asarray(lower) * CM_PER_M).astype(int)
    hi_cm = np.floor(np.asarray(upper) * CM_PER_M).astype(int)
    point = {"type": "array", "minItems": 3, "items": False,
             "prefixItems": [{"type": "integer", "minimum": int(lo_cm[k]), "maximum": int(hi_cm[k])}
                             for k in range(3)]}
    # One row per beat, in order, each naming its beat: the grammar leaves no beat to miss.
    rows = [_params_object({
        "beat": {"const": int(b)},
        "positions": {"type": "array", "minItems": n_drones, "maxItems": n_drones, "items": point},
    }, ("beat", "positions")) for b in beats]
    return _params_object({
        "reading": _reading(),
        "waypoints": {"type": "array", "minItems": len(rows), "prefixItems": rows, "items": False},
    }, ("reading", "waypoints"))
