"""The show as a function of time: chained primitive paths, or interpolated waypoints.

Both kinds of timeline answer ``evaluate(times) -> (pos, vel)`` for any times in the show, so the
renderer samples them at the control rate and reads the timed waypoints at their exact beat
times, and the validator samples them to measure what they ask of the drones.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

from swarmgpt.config import SwarmConfig
from swarmgpt.motion.path import Path, PrimitiveFailure, ease
from swarmgpt.motion.registry import REGISTRY
from swarmgpt.motion.types import Action, Waypoint


#: Share of an action spent speeding up under the even pace (and as much slowing down).
RAMP_SHARE = 0.2
#: The even pace is flown where a check at this rate (Hz, at least this many samples) finds
#: its peak speed and acceleration this share below the limits.
PACE_CHECK_RATE, PACE_CHECK_SAMPLES, PACE_CHECK_MARGIN = 25.0, 65, 0.03
#: The pace within an action follows its beats' pace averaged over about this many beats (a bar
#: of 4/4: the RMS at one beat swings with its kick or snare), kept within this factor of the
#: action's mean pace either way; below this spread it is flown at the even pace.
PACE_SMOOTHING_BEATS, PACE_SPREAD, PACE_FLAT = 4, 2.0, 1e-3
#: Nodes of the loudness time law's integrand: per beat, and at least.
_WARP_NODES_PER_BEAT, _MIN_WARP_NODES = 16, 129
#: The inverse time law: a table of ease over [-1, 2] for the first guess, then Newton steps.
_INVERSE_GRID = np.linspace(-1.0, 2.0, 3001)
_INVERSE_STEPS = 5
#: Within this of 0 or 1, ease(u) is 10u³ (or 1 - 10(1 - u)³) to first order: the first guess
#: is its cube root (the table's linear guess is far off where ease is flat).
_CUBIC_ENDS = 1e-3


def even_progress(u: np.ndarray, ramp: float = RAMP_SHARE) -> np.ndarray:
    """The even-pace time law P(u): progress 0 → 1 over u = t / duration in [0, 1], at a
    constant rate 1 / (1 − ramp) except for a smoothstep speed-up over the first ``ramp`` and a
    slow-down over the last. P' and P'' are 0 at both ends (the action starts and ends at rest,
    its acceleration continuous); beyond [0, 1] the end polynomials continue.

    Args:
        u: any shape, dimensionless.

    Returns:
        P, same shape.
    """
    u = np.asarray(u, dtype=float)
    rate = 1.0 / (1.0 - ramp)

    def ramp_in(v: np.ndarray) -> np.ndarray:  # ∫ smoothstep: x³ − x⁴/2, scaled to the ramp
        x = v / ramp
        return rate * ramp * x ** 3 * (1.0 - 0.5 * x)

    return np.where(u < ramp, ramp_in(u),
                    np.where(u > 1.0 - ramp, 1.0 - ramp_in(1.0 - u), rate * (u - 0.5 * ramp)))


def _even_rate(u: np.ndarray, ramp: float = RAMP_SHARE) -> tuple[np.ndarray, np.ndarray]:
    """P' and P'' of :func:`even_progress` on [0, 1] (u any shape)."""
    rate = 1.0 / (1.0 - ramp)
    x = np.clip(np.minimum(u, 1.0 - u) / ramp, 0.0, 1.0)
    side = np.where(u < 0.5, 1.0, -1.0)
    return rate * x * x * (3.0 - 2.0 * x), side * rate * 6.0 * x * (1.0 - x) / ramp


def smoothed_pace(pace: np.ndarray, beats: int = PACE_SMOOTHING_BEATS) -> np.ndarray:
    """A run of beats' pace averaged over about ``beats`` beats around each (a centred window,
    cut at the run's ends), relative to its mean and kept within [1 / :data:`PACE_SPREAD`,
    :data:`PACE_SPREAD`].

    Args:
        pace: shape (K,), > 0, any scale.

    Returns:
        shape (K,), dimensionless.
    """
    pace = np.asarray(pace, dtype=float)
    half = beats // 2
    window = np.ones(2 * half + 1)
    window[[0, -1]] = 0.5 if beats % 2 == 0 else 1.0
    # The centred part of the full convolutions: "same" would return the window's length for a
    # run shorter than the window (an action of a bar or less).
    def centred(x):
        return np.convolve(x, window, mode="full")[half:half + x.size]

    total = centred(pace) / centred(np.ones_like(pace))
    return np.clip(total / total.mean(), 1.0 / PACE_SPREAD, PACE_SPREAD)


def loudness_progress(beat_u: np.ndarray, pace: np.ndarray, ramp: float = RAMP_SHARE
                      ) -> Callable[[np.ndarray], np.ndarray] | None:
    """A time law P(u) like :func:`even_progress` whose rate follows the beats' pace: P' is
    proportional to the even pace's rate times g(u), g the monotone cubic through each beat's
    :func:`smoothed_pace`. P(0) = 0 and P(1) = 1 (the action starts and ends on its beats),
    P' and P'' are 0 at both ends and P'' is continuous (the drones' acceleration stays
    continuous); P is the integral of a cubic Hermite interpolant of its rate.

    Args:
        beat_u: the action's beats as shares of it, shape (K,), increasing from 0 to 1.
        pace: each of those beats' pace, shape (K,), > 0, any scale.

    Returns:
        P over u (any shape), or None where the pace hardly varies (the even pace then).
    """
    beat_u = np.asarray(beat_u, dtype=float)
    relative = smoothed_pace(pace)
    if beat_u.size < 2 or float(np.ptp(relative)) < PACE_FLAT:
        return None
    g = PchipInterpolator(beat_u, relative)
    u = np.linspace(0.0, 1.0, max(_MIN_WARP_NODES, _WARP_NODES_PER_BEAT * (beat_u.size - 1) + 1))
    rate, slope = _even_rate(u, ramp)
    integrand = CubicHermiteSpline(u, rate * g(u), slope * g(u) + rate * g(u, 1))
    law = integrand.antiderivative()
    total = float(law(1.0))

    def progress(v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        # the action's ends exactly: its start and end are waypoints on the beats
        return np.where(v == 1.0, 1.0, law(v) / total)

    return progress


def ease_inverse(s: np.ndarray) -> np.ndarray:
    """The u with ease(u) = s, for the minimum-jerk law of :func:`swarmgpt.motion.path.ease`
    (which rises monotonically on the whole real line): a guess from a table, the cube root
    near the flat ends, then Newton steps; ease(u) is within ~1e-12 of s. The ends are exact.

    Args:
        s: any shape, in [-31, 32] (ease of [-1, 2]).
    """
    s = np.asarray(s, dtype=float)
    u = np.interp(s, ease(_INVERSE_GRID, 1.0), _INVERSE_GRID)
    u = np.where(np.abs(s) < _CUBIC_ENDS, np.cbrt(s / 10.0),
                 np.where(np.abs(1.0 - s) < _CUBIC_ENDS, 1.0 - np.cbrt((1.0 - s) / 10.0), u))
    for _ in range(_INVERSE_STEPS):
        slope = 30.0 * u * u * (1.0 - u) ** 2
        u = u - np.where(slope > 0.0, (ease(u, 1.0) - s) / np.where(slope > 0.0, slope, 1.0), 0.0)
    # the action's ends exactly: its start and end are waypoints on the beats
    return np.where(s == 0.0, 0.0, np.where(s == 1.0, 1.0, u))


def evenly_paced(path: Path, progress: Callable[[np.ndarray], np.ndarray] = even_progress) -> Path:
    """The same path flown at an even pace: a primitive's eased local time t is replaced by
    the t' where its ease reaches ``progress`` (t' = D·ease⁻¹(P(t / D)), by default
    :func:`even_progress`; :func:`loudness_progress` for a pace that follows the music), so
    an eased motion moves at a steady speed through the middle of its action instead of
    peaking in a bell at 1.9x its mean. The drones visit the same points in the same order (the room and
    every drone's distance travelled, hence its mean speed, are unchanged; the whole group is
    retimed together), start and end at rest on the action's beats, and peak at about 1.25x
    their mean speed: the speed over a part follows its music evenly, not only at its middle.

    Args:
        path: a primitive's path over [0, D].
    """
    duration = path.duration

    def at(t: np.ndarray) -> np.ndarray:
        return path.at(duration * ease_inverse(progress(np.asarray(t, dtype=float) / duration)))

    return Path(duration, at)


def keeps_its_own_time(primitive: Any) -> bool:
    """Whether a primitive states a rate (a parameter per second: a wave's speed, a spin rate):
    retimed, that rate would no longer be what the drones fly, so it keeps its own time law."""
    return any(p.unit.endswith("/s") for p in primitive.params)


def paced(primitive: Any, path: Path) -> Path:
    """A primitive's planned path :func:`evenly_paced`, unless it :func:`keeps_its_own_time`
    (then the path itself); the limits are not checked (see :func:`flown_path`)."""
    return path if keeps_its_own_time(primitive) else evenly_paced(path)


def _keeps_limits(path: Path, config: SwarmConfig) -> bool:
    """Whether ``path`` keeps to the speed and acceleration limits with
    :data:`PACE_CHECK_MARGIN` to spare, checked at :data:`PACE_CHECK_RATE`."""
    # A check at a quarter of the validator's rate with a margin to spare (the validator then
    # checks the chosen path at its full rate): this runs for every action whenever a
    # choreography is planned, and at 200 drones the full check doubled a design's time.
    duration = path.duration
    t = np.linspace(0.0, duration, max(PACE_CHECK_SAMPLES, int(np.ceil(duration * PACE_CHECK_RATE)) + 1))
    _, vel, acc = path.derivatives(t)
    share = 1.0 - PACE_CHECK_MARGIN
    return bool(np.sqrt(np.einsum("ntk,ntk->nt", vel, vel).max(initial=0.0)) <= share * config.limits.v_max
                and np.sqrt(np.einsum("ntk,ntk->nt", acc, acc).max(initial=0.0)) <= share * config.limits.a_max)


def flown_path(primitive: Any, start: np.ndarray, duration: float, params: Mapping[str, Any],
               config: SwarmConfig, drones: np.ndarray | None = None,
               progress: Callable[[np.ndarray], np.ndarray] | None = None) -> Path:
    """The path a primitive flies in a show: paced along ``progress`` (the music's pace, see
    :func:`loudness_progress`) where that keeps to the speed and acceleration limits with
    :data:`PACE_CHECK_MARGIN` to spare, else :func:`evenly_paced` where that does (the even
    pace peaks lower in speed, ~1.6x higher in acceleration), else, and whenever the primitive
    states a rate, its own eased path (so every choreography that validated before still does,
    with the same numbers). The drones visit the same points in the same order whichever it is.

    Raises:
        PrimitiveFailure: the primitive cannot be planned.
    """
    path = primitive.plan(start, duration, params, config, drones)
    if keeps_its_own_time(primitive):
        return path
    for law in ([progress] if progress is not None else []) + [even_progress]:
        flown = evenly_paced(path, law)
        if _keeps_limits(flown, config):
            return flown
    return path


def action_drones(action: Action, n_drones: int) -> np.ndarray:
    """The drone numbers an action moves, shape (k,), int."""
    return np.arange(n_drones) if action.drones == "all" else np.asarray(action.drones, dtype=int)


@dataclasses.dataclass(frozen=True, eq=False)
class PlannedAction:
    """An action with its place in the show and its path.

    Attributes:
        index: position of the action in the choreography's list.
        action: the action.
        drones: the drones it moves, shape (k,).
        t_start, t_end: its start and end beat times, s.
        path: the drones' path over local time [0, t_end − t_start].
    """

    index: int
    action: Action
    drones: np.ndarray
    t_start: float
    t_end: float
    path: Path


def action_progress(beat_times: np.ndarray, beat_pace: np.ndarray | None, start_beat: int,
                    end_beat: int) -> Callable[[np.ndarray], np.ndarray] | None:
    """The :func:`loudness_progress` of an action over beats [start_beat, end_beat], or None
    (the even pace) without a pace or where it hardly varies.

    Args:
        beat_times: shape (B,), s; beat_pace: shape (B,), > 0, or None.
    """
    if beat_pace is None or end_beat <= start_beat:
        return None
    times = np.asarray(beat_times[start_beat:end_beat + 1], dtype=float)
    return loudness_progress((times - times[0]) / (times[-1] - times[0]), beat_pace[start_beat:end_beat + 1])


def plan_actions(actions: list[tuple[int, Action]], beat_times: np.ndarray, config: SwarmConfig,
                 beat_pace: np.ndarray | None = None) -> tuple[list[PlannedAction], list[tuple[int, str]]]:
    """Plan actions in time order, each from where its drones are when it starts, each path as
    :func:`flown_path` flies it: its progress following ``beat_pace`` where one is given.

    Args:
        actions: (index in the choreography, action) pairs whose fields are valid and which do
            not overlap on any drone.
        beat_times: shape (B,), s.
        config: the swarm.
        beat_pace: how fast the show moves at each beat, shape (B,), > 0, any scale (only
            ratios within an action count; :func:`swarmgpt.music.energy.beat_pace` makes it
            from the beats' loudness), or None for the even pace.

    Returns:
        (planned actions in time order, failures as (index, message)); a failed action leaves
        its drones holding.
    """
    state = np.array(config.positions, dtype=float)
    planned, failures = [], []
    for index, action in sorted(actions, key=lambda item: (item[1].start_beat, item[0])):
        drones = action_drones(action, config.n_drones)
        t_start, t_end = float(beat_times[action.start_beat]), float(beat_times[action.end_beat])
        try:
            progress = action_progress(beat_times, beat_pace, action.start_beat, action.end_beat)
            path = flown_path(REGISTRY[action.primitive], state[drones], t_end - t_start, action.params, config,
                              drones, progress)
        except PrimitiveFailure as exc:
            failures.append((index, str(exc)))
            continue
        state[drones] = path.end()
        planned.append(PlannedAction(index, action, drones, t_start, t_end, path))
    return planned, failures


@dataclasses.dataclass(frozen=True, eq=False)
class ActionTimeline:
    """Drones hold at their start until their first action, follow each action's path, and
    hold where it left them until their next."""

    start: np.ndarray  # (n_drones, 3), m
    planned: tuple[PlannedAction, ...]

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at show times ``times`` (shape (T,), s, increasing).

        Returns:
            (pos m, vel m/s), each shape (n_drones, T, 3).
        """
        n, count = self.start.shape[0], times.shape[0]
        pos = np.repeat(self.start[:, None, :], count, axis=1)
        vel = np.zeros((n, count, 3))
        for item in self.planned:
            # A slice for all drones writes far faster than an index array.
            rows = slice(None) if item.drones.size == n else item.drones
            first = np.searchsorted(times, item.t_start, side="left")
            last = np.searchsorted(times, item.t_end, side="right")
            if last > first:
                p, v, _ = item.path.derivatives(times[first:last] - item.t_start)
                pos[rows, first:last] = p
                vel[rows, first:last] = v
            # Later actions of the same drones start at or after t_end and overwrite this hold.
            pos[rows, last:] = item.path.end()[:, None, :]
            vel[rows, last:] = 0.0
        return pos, vel


def waypoint_knots(start: np.ndarray, waypoints: tuple[Waypoint, ...], beat_times: np.ndarray,
                   end_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Knot times and positions of the waypoint interpolant.

    The show starts at the start positions at t = 0 and holds the last waypoint until
    ``end_time``. A knot repeated one second outside each end makes the monotone interpolant's
    slope zero there, so the drones start and finish at rest.

    Returns:
        times, shape (K,), s, increasing; positions, shape (n_drones, K, 3), m.
    """
    times = [float(beat_times[w.beat]) for w in waypoints]
    rows = [w.positions for w in waypoints]
    if times[0] > 0.0:
        times, rows = [0.0, *times], [start, *rows]
    if end_time > times[-1]:
        times, rows = [*times, end_time], [*rows, rows[-1]]
    times = [times[0] - 1.0, *times, times[-1] + 1.0]
    rows = [rows[0], *rows, rows[-1]]
    return np.asarray(times), np.stack(rows, axis=1)


@dataclasses.dataclass(frozen=True, eq=False)
class WaypointTimeline:
    """A C¹ monotone cubic (PCHIP) through every drone's waypoints, per axis: it never
    overshoots a waypoint, so drones stay within the box their waypoints span."""

    spline: PchipInterpolator

    @classmethod
    def build(cls, knot_times: np.ndarray, knot_pos: np.ndarray) -> "WaypointTimeline":
        return cls(PchipInterpolator(knot_times, knot_pos, axis=1))

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities at ``times`` (shape (T,), s): each shape (n_drones, T, 3)."""
        return self.spline(times), self.spline(times, 1)
