"""Data exchanged by the safety stage: :class:`Trajectories` out of the filter,
:class:`SafetyReport` out of the independent certificate."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from swarmgpt.errors import SwarmGPTError
from swarmgpt.motion.types import from_npz_fields, npz_fields


class SafetyInputError(SwarmGPTError):
    """A reference or trajectory set the safety stage cannot work on (wrong shapes, non-finite
    values, a swarm size that does not match the configuration)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectories:
    """The filtered show, as the drones will fly it.

    Attributes:
        rate_hz: rate of the dense samples ``t``/``pos``/``vel``/``acc`` (≥ 100 Hz), Hz.
        t: dense sample times, shape (T,), s.
        pos, vel, acc: the flown (closed-loop predicted) states, shape (n_drones, T, 3),
            m, m/s, m/s².
        control_rate_hz: the filter's step rate, Hz.
        ref_pos, ref_vel: the references sent to each drone's controller at the control rate,
            shape (n_drones, S, 3), m and m/s; sample k is at time k / control_rate_hz.
        iterations: solver iterations per step and drone, shape (S, n_drones), int.
        converged: whether each solve met every tolerance, shape (S, n_drones), bool.
        residual: the largest constraint residual of each solve relative to its family's
            tolerance, shape (S, n_drones) (≤ 1 when converged).
        fallback: which fallback (0 none, 1 soft waypoints, 2 slow down, 3 hold, 4 kept its
            previous plan: no attempt kept the limits where it is about to be flown, or no
            attempt had a backup clear of the other drones', 5 followed its backup: it braked)
            each solve used, shape (S, n_drones), int.
        crowded: where more drones were near a drone than the filter constrains
            (``[filter] max_neighbours``), shape (S, n_drones), bool; None for trajectories
            saved before it was recorded.
        phases: [liftoff, airborne, landing, touchdown] times of a ground-to-ground flight,
            shape (4,), s (the reference's); None for a show flown only in the air. ``t`` then
            runs from liftoff (t[0] < 0: the song starts at t = 0) to after touchdown.
        spread_m: how far the filter moved each drone's reference between its beats to keep a
            crowded crossing apart (:mod:`swarmgpt.safety.spread`), the largest offset, shape
            (n_drones,), m (0 where it was not moved); None for trajectories saved before it.
    """

    rate_hz: float
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    control_rate_hz: float
    ref_pos: np.ndarray
    ref_vel: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    fallback: np.ndarray
    crowded: np.ndarray | None = None
    phases: np.ndarray | None = None
    spread_m: np.ndarray | None = None

    @property
    def n_drones(self) -> int:
        return int(self.pos.shape[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """The fields as a dict of arrays, for ``np.savez`` (``trajectories.npz``)."""
        return npz_fields(self)

    @classmethod
    def from_arrays(cls, arrays: Any) -> "Trajectories":
        data = from_npz_fields(cls, arrays)
        data["rate_hz"] = float(data["rate_hz"])
        data["control_rate_hz"] = float(data["control_rate_hz"])
        return cls(**data)


@dataclasses.dataclass(frozen=True)
class Violation:
    """One failed check: what, which drones, when and by how much.

    ``kind`` is one of ``collision``, ``speed``, ``acceleration``, ``thrust``, ``arena``,
    ``waypoint``. ``value`` and ``limit`` are in the units of the check (scaled distance, m/s,
    m/s², m). ``t_start``/``t_end`` bound the interval in which the check fails, s.
    """

    kind: str
    drones: tuple[int, ...]
    t_start: float
    t_end: float
    value: float
    limit: float
    message: str


#: Violation kinds that make a show unsafe to fly.
FLIGHT_KINDS = ("collision", "speed", "acceleration", "thrust", "arena")
#: Violation kinds that make a safe show miss its design: late or early on a beat.
BEAT_KINDS = ("waypoint",)


@dataclasses.dataclass(frozen=True)
class SafetyReport:
    """The independent certificate of a set of trajectories (see ``safety.certify``).

    Two verdicts, two questions:

    * ``safe``: *safe to fly*: no collision and every limit (speed, acceleration, thrust, the
      arena) held, at every sample. Only this makes a show flyable.
    * ``on_beat``: every drone was where the design wanted it on every beat (within
      ``WAYPOINT_TOLERANCE_M``). A safe show that misses a beat still flies; the misses are
      listed as ``waypoint`` violations.
    """

    safe: bool
    sample_rate_hz: float
    min_scaled_distance: float
    min_distance_m: float
    max_speed_mps: float
    max_acceleration_mps2: float
    min_thrust_mps2: float
    max_thrust_mps2: float
    arena_overshoot_m: float
    max_waypoint_error_m: float
    mean_deviation_m: float
    violations: tuple[Violation, ...] = ()
    #: All failing intervals found; ``violations`` lists at most a capped number of them.
    violation_count: int = 0
    on_beat: bool = True
    #: Failing intervals per kind (all of them, listed or not).
    counts: dict[str, int] = dataclasses.field(default_factory=dict)
    #: Take-off and landing of a ground-to-ground show on their own ({"take-off": {...},
    #: "landing": {...}} with start_s, end_s, min_scaled_distance, min_vertical_gap_m between
    #: drones stacked within each other's horizontal envelope, vertical_envelope_m); empty for a
    #: show flown only in the air.
    phases: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)

    @property
    def certified(self) -> bool:
        """Safe to fly and on the beat: nothing to report."""
        return self.safe and self.on_beat

    @property
    def flight_violations(self) -> tuple[Violation, ...]:
        """The listed violations that make the show unsafe to fly."""
        return tuple(v for v in self.violations if v.kind in FLIGHT_KINDS)

    @property
    def beat_misses(self) -> tuple[Violation, ...]:
        """The listed beats some drone missed."""
        return tuple(v for v in self.violations if v.kind in BEAT_KINDS)

    def verdict(self) -> str:
        """One line: 'SAFE', 'SAFE, 3 beats missed' or 'NOT SAFE (4 violations)'."""
        if not self.safe:
            flight = sum(self.counts.get(k, 0) for k in FLIGHT_KINDS) or self.violation_count
            return f"NOT SAFE ({flight} violation{'s' if flight != 1 else ''})"
        missed = sum(self.counts.get(k, 0) for k in BEAT_KINDS)
        return "SAFE" if self.on_beat else f"SAFE, {missed} beat{'s' if missed != 1 else ''} missed"

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["violations"] = [dataclasses.asdict(v) for v in self.violations]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "SafetyReport":
        data = dict(data)
        data["violations"] = tuple(
            Violation(**{**v, "drones": tuple(v["drones"])}) for v in data.get("violations", []))
        if "on_beat" not in data:
            # Written before the two verdicts: its "safe" covered the beats too, so it stays as
            # strict as it was.
            data["on_beat"] = not any(v.kind in BEAT_KINDS for v in data["violations"])
        if "counts" not in data:
            counts: dict[str, int] = {}
            for v in data["violations"]:
                counts[v.kind] = counts.get(v.kind, 0) + 1
            data["counts"] = counts
        return cls(**data)
