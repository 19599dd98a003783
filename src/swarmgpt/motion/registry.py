"""The motion-primitive registry: the single source of truth for what a choreography may ask.

Each :class:`Primitive` names itself, says in one line what it does, lists its parameters
(:class:`Param`: SI unit, range, default, meaning) and carries its planner. The choreographer
generates the model's catalogue and the JSON Schema of its answers from these fields; the
validator checks answers against them; the renderer plans with the same planners. Every range
here is enforced and every parameter is used by its planner.

Angles are in degrees (``_deg``) because the model writes them; planners convert to radians.
A parameter whose ``default`` is None is required.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Literal, Mapping

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.motion import formations, motions
from swarmgpt.motion.path import Path

ParamKind = Literal["float", "int", "enum", "bool", "points"]
PrimitiveKind = Literal["formation", "motion", "hold"]
Planner = Callable[[np.ndarray, float, Mapping[str, Any], SwarmConfig, np.ndarray], Path]


@dataclasses.dataclass(frozen=True)
class Param:
    """One parameter of a primitive.

    Attributes:
        name: key in the action's ``params``.
        kind: ``float``, ``int``, ``enum`` (one of ``choices``), ``bool``, or ``points`` (a list
            of [x, y, z] rows in m, one per drone of the action).
        unit: SI unit (or ``deg``), "" when dimensionless.
        minimum, maximum: inclusive range for ``float``/``int``; None otherwise.
        default: value used when the parameter is left out; None means required.
        choices: allowed values of an ``enum``.
        meaning: one line for the catalogue.
        arena_axis: "x", "y" or "z" when the value is a coordinate on that axis: for a given
            swarm, :func:`registry_for` narrows the range to the arena's extent.
    """

    name: str
    kind: ParamKind
    unit: str
    minimum: float | None
    maximum: float | None
    default: Any
    choices: tuple[str, ...] = ()
    meaning: str = ""
    arena_axis: str = ""

    @property
    def required(self) -> bool:
        return self.default is None

    def within(self, config: SwarmConfig) -> "Param":
        """This parameter with its range (and default) narrowed to the arena of ``config``."""
        if not self.arena_axis:
            return self
        axis = "xyz".index(self.arena_axis)
        low = max(self.minimum, float(config.flight_arena.lo[axis]))
        high = min(self.maximum, float(config.flight_arena.hi[axis]))
        default = None if self.default is None else min(max(self.default, low), high)
        return dataclasses.replace(self, minimum=low, maximum=high, default=default)

    def check(self, value: Any) -> tuple[Any, str | None]:
        """Normalise ``value`` or say what is wrong with it.

        Returns:
            (value as the planner wants it, None) or (None, problem text starting with
            ``param <name>=<value>``).
        """
        shown = f"param {self.name}={json_repr(value)}"
        if self.kind == "bool":
            return (value, None) if isinstance(value, bool) else (None, f"{shown} must be true or false")
        if self.kind == "enum":
            if value in self.choices:
                return value, None
            return None, f"{shown} must be one of {', '.join(self.choices)}"
        if self.kind == "points":
            return _check_points(self.name, value)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return None, f"{shown} must be {'an integer' if self.kind == 'int' else 'a number'}"
        if self.kind == "int" and not isinstance(value, int):
            return None, f"{shown} must be an integer"
        if value < self.minimum:
            return None, f"{shown} is below its minimum {json_repr(self.minimum)}"
        if value > self.maximum:
            return None, f"{shown} is above its maximum {json_repr(self.maximum)}"
        return (int(value) if self.kind == "int" else float(value)), None


def json_repr(value: Any) -> str:
    """A value as the model wrote it: ``7``, ``2.5``, ``'fast'``, ``true``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    if isinstance(value, str):
        return repr(value)
    return str(value)


def _check_points(name: str, value: Any) -> tuple[Any, str | None]:
    if not isinstance(value, list) or not value:
        return None, f"param {name} must be a non-empty list of [x, y, z] points"
    rows = []
    for k, row in enumerate(value):
        if (not isinstance(row, list) or len(row) != 3 or
                not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in row)):
            return None, f"param {name} row {k} is {json_repr(row)}, need [x, y, z] (3 numbers)"
        rows.append([float(v) for v in row])
    return rows, None


@dataclasses.dataclass(frozen=True)
class Primitive:
    """One entry of the catalogue.

    Attributes:
        name: what the model writes in ``"primitive"``.
        meaning: one line a language model can act on.
        params: its parameters, in catalogue order.
        kind: ``formation`` (flies to a shape), ``motion`` (moves relative to where the drones
            are) or ``hold``.
        planner: (start (n, 3) m, duration s, resolved params, config, drone numbers (n,)) →
            :class:`Path`; raises :class:`~swarmgpt.motion.path.PrimitiveFailure`.
        drone_count: how many drones the action must name, or None for any number.
        example: parameters for the catalogue's example and the gallery.
    """

    name: str
    meaning: str
    params: tuple[Param, ...]
    kind: PrimitiveKind
    planner: Planner
    drone_count: int | None = None
    example: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def resolve(self, params: Mapping[str, Any]) -> dict[str, Any]:
        """``params`` with every left-out optional parameter set to its default."""
        return {p.name: params.get(p.name, p.default) for p in self.params}

    def plan(self, start: np.ndarray, duration: float, params: Mapping[str, Any],
             config: SwarmConfig, drones: np.ndarray | None = None) -> Path:
        """The path of the drones starting at ``start`` (shape (n, 3), m) over ``duration`` s."""
        drones = np.arange(start.shape[0]) if drones is None else np.asarray(drones)
        return self.planner(np.asarray(start, dtype=float), float(duration), self.resolve(params), config, drones)


def _float(name, unit, lo, hi, default, meaning) -> Param:
    return Param(name, "float", unit, float(lo), float(hi), default, (), meaning)


def _int(name, lo, hi, default, meaning) -> Param:
    return Param(name, "int", "", lo, hi, default, (), meaning)


def _enum(name, choices, default, meaning) -> Param:
    return Param(name, "enum", "", None, None, default, tuple(choices), meaning)


def _coordinate(name, axis, default, meaning) -> Param:
    return Param(name, "float", "m", -50.0, 50.0, default, (), meaning, arena_axis=axis)


def _height(default=1.0, meaning="height of the formation above the floor") -> Param:
    return _coordinate("height_m", "z", default, meaning)


_SPACING = _float("spacing_m", "m", 0.0, 5.0, 0.0,
                  "distance between neighbouring drones; 0 uses the swarm's configured spacing")

_PRIMITIVES = (
    Primitive("hold", "stay in place (gaps between actions are holds too)", (), "hold", motions.plan_hold),
    Primitive(
        "rotate", "turn the drones rigidly about an axis through their centre",
        (_float("angle_deg", "deg", -720, 720, None, "angle to turn; positive is counter-clockwise seen from +axis"),
         _enum("axis", ("x", "y", "z"), "z", "axis to turn about (z is vertical)")),
        "motion", motions.plan_rotate, example={"angle_deg": 90, "axis": "z"}),
    Primitive("center", "slide the drones so their centre is over the middle of the room, keeping shape and heights",
              (), "motion", motions.plan_center),
    Primitive("move_z", "move the drones straight up or down",
              (_float("dz_m", "m", -3, 3, None, "height change; negative goes down"),),
              "motion", motions.plan_move_z, example={"dz_m": 0.5}),
    Primitive("move", "fly one drone to a point in the room",
              (_coordinate("x_m", "x", None, "target x"), _coordinate("y_m", "y", None, "target y"),
               _coordinate("z_m", "z", None, "target height")),
              "motion", motions.plan_move, drone_count=1, example={"x_m": 0.0, "y_m": 0.0, "z_m": 1.8}),
    Primitive("swap", "two drones trade places along a half circle", (), "motion", motions.plan_swap, drone_count=2),
    Primitive(
        "spiral", "circle the centre while the drones move outward (or inward) and climb",
        (_float("turns", "", -3, 3, 1.0, "turns about the vertical axis; negative is clockwise"),
         _float("radius_factor", "", 0.25, 3, 1.5, "final distance from the centre divided by the initial one"),
         _float("rise_m", "m", -2, 2, 0.0, "height gained")),
        "motion", motions.plan_spiral, example={"turns": 0.5, "radius_factor": 1.4, "rise_m": 0.3}),
    Primitive(
        "spiral_speed", "circle the centre at a given rate while the circle widens or narrows at a given rate",
        (_float("rate_deg_s", "deg/s", -360, 360, None, "average turning rate; negative is clockwise"),
         _float("growth_m_s", "m/s", -0.5, 0.5, 0.1, "average rate at which the distance from the centre grows")),
        "motion", motions.plan_spiral_speed, example={"rate_deg_s": 30, "growth_m_s": 0.05}),
    Primitive(
        "helix", "circle the centre while climbing, opening into a helical stair",
        (_float("turns", "", -4, 4, 1.0, "turns about the vertical axis; negative is clockwise"),
         _float("rise_m", "m", -2, 2, None, "height every drone gains"),
         _float("height_spread_m", "m", 0, 2, 0.0, "extra height, shared out by each drone's angle around the centre")),
        "motion", motions.plan_helix, example={"turns": 0.5, "rise_m": 0.5, "height_spread_m": 0.6}),
    Primitive(
        "twister", "a tornado: spin about the centre, inner drones faster, outer drones rising into a funnel",
        (_float("spin_deg_s", "deg/s", -360, 360, 90.0, "average spin rate of the outermost drones (inner ones up to twice it)"),
         _float("layer_spacing_m", "m", 0, 0.5, 0.2, "height gained per spacing of distance from the centre")),
        "motion", motions.plan_twister, example={"spin_deg_s": 30, "layer_spacing_m": 0.2}),
    Primitive(
        "zig_zag", "neighbouring drones swing in opposite directions, then return",
        (_int("steps", 1, 16, 4, "number of swings"),
         _float("offset_m", "m", 0, 1.5, 0.3, "sideways (y) swing"),
         _float("height_offset_m", "m", -1, 1, 0.0, "vertical swing")),
        "motion", motions.plan_zig_zag, example={"steps": 2, "offset_m": 0.3, "height_offset_m": 0.2}),
    Primitive(
        "wave", "a standing wave ripples vertically across the drones, like a drum skin",
        (_int("mu1", 1, 4, 1, "mode number along x (number of humps)"),
         _int("mu2", 1, 4, 1, "mode number along y (number of humps)"),
         _float("amplitude_m", "m", 0.05, 1.0, 0.3, "peak height change"),
         _float("speed_m_s", "m/s", 0.1, 3.0, 0.5, "wave speed c; sets the frequency ω = cπ√(μ₁²/a² + μ₂²/b²)"),
         _float("phase_deg", "deg", -180, 180, 0.0, "phase of the oscillation at the action's start")),
        "motion", motions.plan_wave, example={"mu1": 2, "mu2": 1, "amplitude_m": 0.3, "speed_m_s": 0.6}),
    Primitive(
        "form_circle", "fly into a horizontal circle",
        (_height(), _float("radius_m", "m", 0, 20, 0.0, "circle radius; 0 chooses it from the spacing")),
        "formation", formations.plan_form_circle, example={"height_m": 1.2}),
    Primitive(
        "form_star", "fly into a five-pointed star outline",
        (_height(), _SPACING,
         _float("radius_step_m", "m", 0.2, 3, 0.8, "how far the star's tips reach beyond its notches")),
        "formation", formations.plan_form_star, example={"height_m": 1.2, "radius_step_m": 0.8}),
    Primitive(
        "form_cone", "fly into a cone of rings, apex on top (or at the bottom when inverted)",
        (_height(0.5, "height of the lowest ring"),
         _float("layer_height_m", "m", 0.1, 1.5, 0.4, "height between rings"), _SPACING,
         Param("inverted", "bool", "", None, None, False, (), "apex at the bottom")),
        "formation", formations.plan_form_cone, example={"height_m": 0.5, "layer_height_m": 0.4}),
    Primitive(
        "form_line", "fly into a straight horizontal line",
        (_height(), _SPACING, _enum("axis", ("x", "y"), "x", "direction of the line")),
        "formation", formations.plan_form_line, example={"height_m": 1.5, "axis": "y"}),
    Primitive(
        "form_grid", "fly into a flat grid",
        (_height(), _SPACING, _int("columns", 0, 100, 0, "drones per row; 0 makes it as square as possible")),
        "formation", formations.plan_form_grid, example={"height_m": 1.0}),
    Primitive(
        "form_layers", "fly into stacked grids, alternate layers offset by half a spacing",
        (_int("layers", 1, 6, 2, "number of layers"),
         _float("layer_height_m", "m", 0.3, 2, 0.8, "height between layers"),
         _height(0.6, "height of the lowest layer"), _SPACING),
        "formation", formations.plan_form_layers, example={"layers": 2, "layer_height_m": 0.8}),
    Primitive(
        "form_sphere", "fly onto the surface of a sphere",
        (_height(1.5, "height of the sphere's centre"),
         _float("radius_m", "m", 0, 10, 0.0, "sphere radius; 0 chooses the smallest that keeps the spacing")),
        "formation", formations.plan_form_sphere, example={"height_m": 1.6}),
    Primitive(
        "form_points", "fly into a formation given as one point per drone",
        (Param("points", "points", "m", None, None, None, (), "one [x, y, z] per drone of the action; drones are assigned to the nearest points"),),
        "formation", formations.plan_form_points),
)

#: All primitives by name, in catalogue order; coordinate ranges are the widest any arena may
#: allow (see :func:`registry_for`).
REGISTRY: dict[str, Primitive] = {p.name: p for p in _PRIMITIVES}


def registry_for(config: SwarmConfig) -> dict[str, Primitive]:
    """The registry for one swarm: every coordinate parameter's range narrowed to its arena.
    Validation uses it; prompts and answer schemas should too."""
    return {name: dataclasses.replace(p, params=tuple(q.within(config) for q in p.params))
            for name, p in REGISTRY.items()}
