"""The design measures: what a brief asks for, computed on rendered motion (never on the
model's say-so). One module owns them; the designer, the report and the bench all call it.

Every measure is taken over a time window of the reference (a part of the song, or one
candidate action's path), over every drone and sample of that window:

* ``mean_speed`` / ``peak_speed``: ‖v‖, m/s;
* ``mean_height``: z, m;
* ``spread``: RMS horizontal distance of the drones from the swarm's centre, m;
* ``circling``: the share of motion that is tangential about the swarm's centre in the
  horizontal plane, Σ|v_t| / Σ‖v‖ (1 for a rigid turn about z, 0 for a climb or a straight
  slide), dimensionless;
* ``amplitude``: mean over drones of the largest distance from where the window starts, m
  ("bigger motions");
* ``moving``: share of drones whose peak speed exceeds :data:`STILL_SPEED`.

Primitives per part and the per-part change against a previous version are read from the
choreography and from two such measure sets.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

#: A drone slower than this over a whole window is not moving, m/s.
STILL_SPEED = 0.02
#: Below this speed a sample says nothing about the direction of motion, m/s.
DIRECTION_SPEED = 1e-3
NAMES = ("mean_speed", "peak_speed", "mean_height", "spread", "circling", "amplitude", "moving")
UNITS = {"mean_speed": "m/s", "peak_speed": "m/s", "mean_height": "m", "spread": "m",
         "circling": "", "amplitude": "m", "moving": ""}


@dataclasses.dataclass(frozen=True)
class Measures:
    """The measures of one window (see the module docstring for each)."""

    mean_speed: float
    peak_speed: float
    mean_height: float
    spread: float
    circling: float
    amplitude: float
    moving: float

    def to_dict(self) -> dict[str, float]:
        return {k: round(float(v), 4) for k, v in dataclasses.asdict(self).items()}

    def __getitem__(self, name: str) -> float:
        return float(getattr(self, name))


def measure(pos: np.ndarray, vel: np.ndarray) -> Measures:
    """The measures of one window.

    Args:
        pos: positions, shape (n_drones, T, 3), m, T ≥ 1.
        vel: velocities, shape (n_drones, T, 3), m/s.
    """
    pos, vel = np.asarray(pos, dtype=float), np.asarray(vel, dtype=float)
    speed = np.linalg.norm(vel, axis=-1)  # (n, T)
    centre = pos.mean(axis=0, keepdims=True)  # (1, T, 3)
    offset = (pos - centre)[..., :2]
    radius = np.linalg.norm(offset, axis=-1)
    relative = (vel - vel.mean(axis=0, keepdims=True))[..., :2]
    cross = offset[..., 0] * relative[..., 1] - offset[..., 1] * relative[..., 0]
    tangential = np.where(radius > 1e-6, np.abs(cross) / np.maximum(radius, 1e-6), 0.0)
    moving_total = speed[speed > DIRECTION_SPEED].sum()
    circling = float(tangential[speed > DIRECTION_SPEED].sum() / moving_total) if moving_total > 0 else 0.0
    excursion = np.linalg.norm(pos - pos[:, :1], axis=-1).max(axis=1)  # (n,)
    return Measures(
        mean_speed=float(speed.mean()), peak_speed=float(speed.max()),
        mean_height=float(pos[..., 2].mean()),
        spread=float(np.sqrt((radius ** 2).mean())),
        circling=min(circling, 1.0), amplitude=float(excursion.mean()),
        moving=float((speed.max(axis=1) > STILL_SPEED).mean()))


def window(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """Indices of the samples ``t`` (shape (T,), s) in [start, end] (at least one)."""
    inside = np.flatnonzero((t >= start - 1e-9) & (t <= end + 1e-9))
    return inside if inside.size else np.array([int(np.argmin(np.abs(t - start)))])


def measure_reference(reference: Any, beat_times: np.ndarray,
                      spans: Sequence[tuple[int, int]]) -> list[Measures]:
    """The measures of each span of beats of a rendered reference.

    Args:
        reference: a :class:`~swarmgpt.motion.types.Reference` (``t`` may start before 0: a
            take-off; the spans are in song time).
        beat_times: the song's beat times, shape (B,), s.
        spans: (start beat, end beat) per window.
    """
    out = []
    for start, end in spans:
        k = window(reference.t, float(beat_times[start]), float(beat_times[end]))
        out.append(measure(reference.pos[:, k], reference.vel[:, k]))
    return out


def primitives_in(choreography: Any, start_beat: int, end_beat: int) -> list[str]:
    """Primitives of the actions that overlap beats [start_beat, end_beat), in time order."""
    return [a.primitive for a in sorted(choreography.actions, key=lambda a: a.start_beat)
            if a.start_beat < end_beat and a.end_beat > start_beat]


def sixth_edges(start: float, end: float) -> np.ndarray:
    """The edges of six equal time windows of [start, end] s, shape (7,)."""
    return np.linspace(start, end, 7)


def sixths(reference: Any, start: float, end: float) -> list[Measures]:
    """The measures of six equal time windows of [start, end] s (what Fig. 3 of the paper
    plots: over the song, or over its beats, where a choreography can move)."""
    edges = sixth_edges(start, end)
    return [measure(reference.pos[:, k], reference.vel[:, k])
            for k in (window(reference.t, a, b) for a, b in zip(edges[:-1], edges[1:]))]


def rank_correlation(a: Sequence[float], b: Sequence[float]) -> float:
    """Spearman's rank correlation of two equally long sequences (0 when either is constant)."""
    from scipy.stats import spearmanr

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return 0.0
    return float(spearmanr(a, b).statistic)


def same_motion(before: Any, after: Any, beat_times: np.ndarray, span: tuple[int, int],
                tolerance: float = 1e-6) -> bool:
    """Whether two references move every drone identically over beats ``span``."""
    a = window(before.t, float(beat_times[span[0]]), float(beat_times[span[1]]))
    b = window(after.t, float(beat_times[span[0]]), float(beat_times[span[1]]))
    if a.size != b.size or before.pos.shape[0] != after.pos.shape[0]:
        return False
    return bool(np.abs(before.pos[:, a] - after.pos[:, b]).max() <= tolerance)
