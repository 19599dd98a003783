"""Data exchanged by the motion stage: :class:`Choreography` in, :class:`Reference` out.

The public choreography file (JSON; SI units, world frame z up, drones indexed from 0, beats
index the analysis' beat list)::

    {"modality": "primitives",
     "actions": [{"primitive": "rotate", "drones": "all", "start_beat": 0, "end_beat": 8,
                  "params": {"angle_deg": 90, "axis": "z"}}]}
    {"modality": "waypoints",
     "waypoints": [{"beat": 0, "positions": [[0.0, 0.0, 1.0], [0.6, 0.0, 1.0]]},
                   {"beat": 4, "positions": [[0.6, 0.0, 1.0], [0.0, 0.0, 1.0]]}]}

An optional top-level ``"reading"`` string keeps the designer's reading of the music (mood,
major/minor, plan); it does not change the motion. An optional ``"lights"`` object holds LED
settings (``swarmgpt.lights.LightStyle`` fields, e.g. ``{"palette": "rainbow",
"flash_strength": 0.4}``); the motion stage carries it unread.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

import numpy as np

Modality = Literal["primitives", "waypoints"]


@dataclasses.dataclass(frozen=True)
class Action:
    """One primitive applied to some drones from one beat to a later one.

    ``drones`` is ``"all"`` or a tuple of drone indices. ``params`` holds the primitive's
    parameters in the units its registry entry states.
    """

    primitive: str
    drones: str | tuple[int, ...]
    start_beat: int
    end_beat: int
    params: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"primitive": self.primitive,
                "drones": self.drones if isinstance(self.drones, str) else list(self.drones),
                "start_beat": self.start_beat, "end_beat": self.end_beat,
                "params": dict(self.params)}


@dataclasses.dataclass(frozen=True, eq=False)
class Waypoint:
    """Every drone's position at one beat. ``positions`` has shape (n_drones, 3), m."""

    beat: int
    positions: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"beat": self.beat, "positions": self.positions.tolist()}


@dataclasses.dataclass(frozen=True, eq=False)
class Choreography:
    """A validated design in one of the two modalities (the other list is empty)."""

    modality: Modality
    actions: tuple[Action, ...] = ()
    waypoints: tuple[Waypoint, ...] = ()
    reading: str = ""
    lights: dict[str, Any] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"modality": self.modality}
        if self.reading:
            out["reading"] = self.reading
        if self.lights:
            out["lights"] = dict(self.lights)
        if self.modality == "primitives":
            out["actions"] = [a.to_dict() for a in self.actions]
        else:
            out["waypoints"] = [w.to_dict() for w in self.waypoints]
        return out

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Choreography) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


@dataclasses.dataclass(frozen=True, eq=False)
class Reference:
    """What the choreography asks every drone to do, before any safety correction.

    Show time is song time: beat 0 of the song is at t = 0.

    Attributes:
        rate_hz: sample rate of ``t``/``pos``/``vel``, Hz.
        t: sample times, shape (T,), s, ``t[k] = t[0] + k / rate_hz``: from 0 to the song's end
            for a choreography alone, from liftoff (t[0] < 0) to after touchdown for a whole
            flight (:func:`swarmgpt.motion.flight.ground_to_ground`).
        pos: reference positions r_n(t), shape (n_drones, T, 3), m.
        vel: reference velocities, shape (n_drones, T, 3), m/s.
        waypoint_times: beat times with a timed waypoint, shape (W,), s, increasing.
        waypoint_pos: where each drone must be at each waypoint time, shape (n_drones, W, 3), m.
        waypoint_mask: which (drone, waypoint) pairs are enforced, shape (n_drones, W), bool.
        waypoint_beats: the beat index of each waypoint, shape (W,); -1 for the take-off
            and landing waypoints, which belong to no beat.
        phases: [liftoff, airborne, landing, touchdown] times of a whole flight, shape (4,), s;
            None for a choreography alone (in the air from start to end).
    """

    rate_hz: float
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    waypoint_times: np.ndarray
    waypoint_pos: np.ndarray
    waypoint_mask: np.ndarray
    waypoint_beats: np.ndarray
    phases: np.ndarray | None = None

    @property
    def n_drones(self) -> int:
        return int(self.pos.shape[0])

    @property
    def duration(self) -> float:
        """Length of the reference, s."""
        return float(self.t[-1] - self.t[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """The fields as a dict of arrays, for ``np.savez``."""
        return npz_fields(self)

    @classmethod
    def from_arrays(cls, arrays: Any) -> "Reference":
        data = from_npz_fields(cls, arrays)
        data["rate_hz"] = float(data["rate_hz"])
        return cls(**data)


def npz_fields(record: Any) -> dict[str, np.ndarray]:
    """A dataclass of arrays as a dict for ``np.savez``; optional fields that are None are left
    out."""
    return {f.name: np.asarray(getattr(record, f.name)) for f in dataclasses.fields(record)
            if getattr(record, f.name) is not None}


def from_npz_fields(cls: type, arrays: Any) -> dict[str, Any]:
    """The fields of ``cls`` read from ``arrays`` (an npz): optional fields (recorded by later
    versions) may be absent; a missing required field raises KeyError with its name."""
    return {f.name: np.asarray(arrays[f.name]) for f in dataclasses.fields(cls)
            if f.name in arrays or f.default is dataclasses.MISSING}
