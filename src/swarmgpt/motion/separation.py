"""Whether a choreography leaves the drones room: separation in the reference itself.

The safety filter makes any reference collision-free, but it can only do so on the beat if the
reference lets it. Two drones that the design puts inside each other's envelope at a beat where
the certificate holds them to their positions (an action's start or end) cannot be there and
apart at once: one of them misses the beat, and a crowd of them (a 50-drone grid shrunk to a
quarter of its size) turns into minutes of filtering and a show that is not certified. So the
motion stage checks the reference before anything flies:

- at every beat where an action ends, every two drones keep :data:`BEAT_CLEARANCE` (scaled by
  the envelope, Θ = 2·radii per axis; 1 is touching envelopes);
- between beats a pair may pass through each other's envelope (a crossing: the filter swerves
  around it), but not stay inside it for longer than :data:`MAX_OVERLAP_S`.

Each problem names the action, the beat, the drones and the numbers, so a language model (or a
person) can fix them all in one go.
"""

from __future__ import annotations

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.motion.clearance import BEAT_CLEARANCE, close_pairs
from swarmgpt.motion.timeline import ActionTimeline, PlannedAction

#: Longest time two drones may spend inside each other's envelope in the reference, s.
MAX_OVERLAP_S = 1.0
#: Samples per second of the overlap check (a crossing at 1.73 m/s each lasts ≥ 0.07 s per
#: 0.25 m of envelope, so only overlaps far longer than a sample interval are reported).
OVERLAP_SAMPLE_RATE_HZ = 4.0


def _owner(planned: tuple[PlannedAction, ...], drones: tuple[int, int], t: float,
           ending: bool) -> PlannedAction | None:
    """The action of one of ``drones`` that ends at ``t`` (``ending``) or is flying at ``t``."""
    for item in planned:
        if not set(drones) & set(item.drones.tolist()):
            continue
        if ending and abs(item.t_end - t) < 1e-9:
            return item
        if not ending and item.t_start - 1e-9 <= t <= item.t_end + 1e-9:
            return item
    return None


def _label(item: PlannedAction | None) -> str:
    if item is None:
        return "the start layout"
    a = item.action
    return f"action {item.index} ({a.primitive}) between beats {a.start_beat} and {a.end_beat}"


def _pair_text(points: np.ndarray, i: int, j: int, scaled: float) -> str:
    gap = float(np.linalg.norm(points[i] - points[j]))
    return f"drones {i} and {j} would be {gap:.2f} m apart (scaled distance {scaled:.2f})"


def separation_problems(timeline: ActionTimeline, beat_times: np.ndarray, end_time: float,
                        config: SwarmConfig) -> list[str]:
    """Every separation problem of a primitives show, one line per action (see the module).

    Args:
        timeline: the planned actions from ``config.positions``.
        beat_times: the song's beats, shape (B,), s.
        end_time: the show's end, s.
    """
    if config.n_drones < 2 or not timeline.planned:
        return []
    lines, reported = _beat_problems(timeline, beat_times, config)
    return lines + _overlap_problems(timeline, end_time, config, reported)


def _beat_problems(timeline: ActionTimeline, beat_times: np.ndarray, config: SwarmConfig
                   ) -> tuple[list[str], set[int]]:
    """One line per action whose end beat leaves some pair closer than :data:`BEAT_CLEARANCE`,
    and every such pair (key i·n + j)."""
    planned = timeline.planned
    ends = np.unique([item.action.end_beat for item in planned]).astype(int)
    times = np.asarray(beat_times, dtype=float)[ends]
    pos, _ = timeline.evaluate(times)
    n = config.n_drones
    found: dict[int, str] = {}
    # A pair left too close stays so through the actions after it: name it once, at the action
    # that brought it there.
    reported: set[int] = set()
    for k, (beat, t) in enumerate(zip(ends, times)):
        points = pos[:, k]
        pairs, dist = close_pairs(points, config.theta, BEAT_CLEARANCE)
        keys = pairs[:, 0] * n + pairs[:, 1]
        new = ~np.isin(keys, list(reported))
        reported.update(keys.tolist())
        if not new.any():
            continue
        pairs, dist = pairs[new], dist[new]
        i, j = (int(v) for v in pairs[0])
        owner = _owner(planned, (i, j), float(t), ending=True)
        slot = -1 if owner is None else owner.index
        if slot in found:
            continue
        more = f", and {len(pairs) - 1} more pairs" if len(pairs) > 1 else ""
        room = BEAT_CLEARANCE / max(float(dist[0]), 1e-3)
        found[slot] = (
            f"{_label(owner)}: at beat {beat} {_pair_text(points, i, j, float(dist[0]))}{more}; at an "
            f"action's end every two drones keep ≥ {BEAT_CLEARANCE} (radii {list(config.radii)} m): "
            f"give them about {room:.1f}× the room (a wider formation, a smaller contraction)")
    return list(found.values()), reported


def _overlap_problems(timeline: ActionTimeline, end_time: float, config: SwarmConfig,
                      reported: set[int]) -> list[str]:
    """One line per action during which some pair not in ``reported`` stays inside each other's
    envelope for more than :data:`MAX_OVERLAP_S`."""
    times = np.arange(0.0, end_time + 1e-9, 1.0 / OVERLAP_SAMPLE_RATE_HZ)
    pos, _ = timeline.evaluate(times)
    n = config.n_drones
    open_runs: dict[int, int] = {}  # pair key i·n + j → first sample of its current overlap
    runs: list[tuple[int, int, int]] = []  # (pair key, first sample, last sample)
    for k in range(times.size):
        pairs, _ = close_pairs(pos[:, k], config.theta, 1.0)
        now = set((pairs[:, 0] * n + pairs[:, 1]).tolist())
        for key in now - open_runs.keys():
            open_runs[key] = k
        for key in open_runs.keys() - now:
            runs.append((key, open_runs.pop(key), k - 1))
    runs += [(key, first, times.size - 1) for key, first in open_runs.items()]
    found: dict[int, str] = {}
    for key, first, last in sorted(runs, key=lambda run: run[1] - run[2]):
        seconds = (last - first) / OVERLAP_SAMPLE_RATE_HZ
        if seconds <= MAX_OVERLAP_S or key in reported:
            continue
        i, j = divmod(key, n)
        owner = _owner(timeline.planned, (i, j), float(times[first]), ending=False)
        slot = -1 if owner is None else owner.index
        if slot in found:
            continue
        found[slot] = (f"{_label(owner)}: drones {i} and {j} would fly inside each other's envelope "
                       f"for {seconds:.1f} s from {times[first]:.1f} s (at most {MAX_OVERLAP_S} s, a "
                       f"crossing; radii {list(config.radii)} m): keep them apart")
    return list(found.values())

