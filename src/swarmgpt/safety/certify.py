"""The independent safety certificate: sample what is flown densely and check every limit.

Plain numpy, with no code shared with the filter: it trusts nothing but the trajectories handed
to it (and samples them at ≥ 100 Hz, resampling coarser ones), so a bug in the solver cannot hide
a violation. Besides the given velocities and accelerations it also checks what the positions
themselves imply (chord speed ‖Δp‖/h and second differences ‖Δ²p‖/h², which by the mean-value
theorem never exceed the true maxima), so trajectories whose derivatives disagree with their
positions cannot pass either.

Pairs are checked with a sorted sweep: per time sample the drones are sorted along an oblique
direction and only pairs closer than a cutoff along it are measured, so 500 drones over a 3-minute show
take seconds.
"""

from __future__ import annotations

import numpy as np

from swarmgpt.config import GRAVITY, SwarmConfig
from swarmgpt.motion.types import Reference
from swarmgpt.safety.types import (BEAT_KINDS, FLIGHT_KINDS, SafetyInputError, SafetyReport,
                                   Trajectories, Violation)

MIN_RATE_HZ = 100.0
WAYPOINT_TOLERANCE_M = 0.1
RELATIVE_TOLERANCE = 1e-6  # on speed, acceleration and thrust limits: float round-off only
ARENA_TOLERANCE_M = 1e-9
#: Violations listed per kind (all are counted in ``violation_count``).
MAX_LISTED_PER_KIND = 25
_SWEEP_CHUNK_ELEMENTS = 1_000_000
#: Slack (scaled distance) the block sweep allows for motion between a block's centre and its ends.
_BLOCK_MARGIN = 0.2
#: Sweep direction: oblique to any grid a formation is likely to sit on, so that rows and columns
#: of drones spread out along it instead of sharing one coordinate.
_SWEEP_DIRECTION = np.array([1.0, 0.618034, 0.1]) / np.linalg.norm([1.0, 0.618034, 0.1])


def _resample(t, pos, vel, acc, rate_hz):
    """Quintic Hermite resampling of (N, T, 3) samples at ``rate_hz`` (exact for quintics)."""
    t_new = np.arange(t[0], t[-1] + 0.5 / rate_hz, 1.0 / rate_hz)
    t_new = t_new[t_new <= t[-1] + 1e-12]
    k = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, t.size - 2)
    h = (t[k + 1] - t[k])[None, :, None]
    s = ((t_new - t[k]) / (t[k + 1] - t[k]))[None, :, None]
    p0, p1, v0, v1, a0, a1 = pos[:, k], pos[:, k + 1], vel[:, k], vel[:, k + 1], acc[:, k], acc[:, k + 1]
    # Monomial coefficients c0..c5 of the quintic on s ∈ [0, 1] matching p, h·v, h²·a at both ends.
    V0, V1, A0, A1 = h * v0, h * v1, h * h * a0, h * h * a1
    c3 = 10 * (p1 - p0) - 6 * V0 - 4 * V1 - 1.5 * A0 + 0.5 * A1
    c4 = -15 * (p1 - p0) + 8 * V0 + 7 * V1 + 1.5 * A0 - A1
    c5 = 6 * (p1 - p0) - 3 * V0 - 3 * V1 - 0.5 * A0 + 0.5 * A1
    c = [p0, V0, A0 / 2, c3, c4, c5]
    p = sum(c[i] * s**i for i in range(6))
    v = sum(i * c[i] * s ** (i - 1) for i in range(1, 6)) / h
    a = sum(i * (i - 1) * c[i] * s ** (i - 2) for i in range(2, 6)) / h**2
    return t_new, p, v, a


def _runs(flags: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs of True in each row of ``flags`` (N, T): (row, first, last) sample indices."""
    padded = np.pad(flags.astype(np.int8), ((0, 0), (1, 1)))
    edges = np.diff(padded, axis=1)
    rows, starts = np.nonzero(edges == 1)
    _, ends = np.nonzero(edges == -1)
    return list(zip(rows.tolist(), starts.tolist(), (ends - 1).tolist()))


class _Findings:
    """Collects violations: all counted, at most MAX_LISTED_PER_KIND listed per kind (worst first)."""

    def __init__(self):
        self.by_kind: dict[str, list[Violation]] = {}

    def add(self, violation: Violation) -> None:
        self.by_kind.setdefault(violation.kind, []).append(violation)

    def per_drone(self, kind, t, values, bad, limit, worse, describe) -> None:
        """One violation per run of ``bad`` (N, T) samples; ``worse`` picks the worst value."""
        for drone, first, last in _runs(bad):
            segment = values[drone, first:last + 1]
            worst = float(segment.max() if worse == "max" else segment.min())
            self.add(Violation(kind, (drone,), float(t[first]), float(t[last]), worst, float(limit),
                               describe(drone, worst, t[first], t[last])))

    def listed(self) -> tuple[tuple[Violation, ...], dict[str, int]]:
        """The worst violations of each kind, and how many of each kind were found."""
        out, counts = [], {}
        for kind, items in self.by_kind.items():
            counts[kind] = len(items)
            lower_is_worse = kind == "collision"
            items = sorted(items, key=lambda v: v.value if lower_is_worse else -v.value)
            out.extend(items[:MAX_LISTED_PER_KIND])
        return tuple(out), counts


def _sorted_sweep(q: np.ndarray, cutoff_margin: float, threshold: float):
    """All pairs of each time sample closer than max(threshold, closest) + cutoff_margin.

    Args:
        q: scaled positions, shape (C, N, 3).

    Returns:
        (sample, i, j) int arrays and their distances, i < j.
    """
    n = q.shape[1]
    along = q @ _SWEEP_DIRECTION  # |Δ along| ≤ ‖Δq‖, so pairs far along it are far
    order = np.argsort(along, axis=1, kind="stable")
    qs = np.take_along_axis(q, order[..., None], axis=1)
    along = np.take_along_axis(along, order, axis=1)
    # Sorted neighbours bound the closest distance from above; every pair that could be closer
    # (or under the threshold) is nearer than the cutoff along the sweep direction.
    upper = min(float(np.linalg.norm(qs[:, m:] - qs[:, :-m], axis=-1).min()) for m in range(1, min(3, n - 1) + 1))
    cutoff = max(upper, threshold) + cutoff_margin
    found = []
    for m in range(1, n):
        near = (along[:, m:] - along[:, :-m]) <= cutoff
        if not near.any():
            break
        c_idx, i_idx = np.nonzero(near)
        d = np.linalg.norm(qs[c_idx, i_idx + m] - qs[c_idx, i_idx], axis=-1)
        keep = d <= cutoff
        a, b = order[c_idx[keep], i_idx[keep]], order[c_idx[keep], i_idx[keep] + m]
        found.append((c_idx[keep], np.minimum(a, b), np.maximum(a, b), d[keep]))
    if not found:
        empty = np.zeros(0, dtype=int)
        return empty, empty, empty, np.zeros(0)
    return tuple(np.concatenate(parts) for parts in zip(*found))


def _pair_sweep(points: np.ndarray, scale: np.ndarray, threshold: float):
    """Closest pair over time, and every (time, i, j, distance) closer than ``threshold``.

    The sweep runs on one sample per block of B samples; no drone moves more than ``step`` (scaled)
    between samples, so a pair's distance anywhere in a block is within 2·step·(B//2) of its value
    at the block's centre. Pairs near enough at the centre are then measured at every sample of
    the block: exact, at a fraction of the cost of sweeping every sample.

    Args:
        points: positions, shape (N, T, 3), m.
        scale: per-axis divisor (Θ for the scaled distance, ones for metres), shape (3,).
        threshold: report pairs with distance < threshold (0 reports none).

    Returns:
        (min distance, (i, j, time index) of it, close) with close an array (C, 4) of
        (time index, i, j, distance), i < j.
    """
    n, T, _ = points.shape
    if n < 2:
        return np.inf, None, np.zeros((0, 4))
    q_all = points / scale
    step = float(np.linalg.norm(np.diff(q_all, axis=1), axis=-1).max()) if T > 1 else 0.0
    half = int(min(T // 2, _BLOCK_MARGIN // (2 * step))) if step > 0 else T // 2
    block = 2 * half + 1
    margin = 2 * step * half
    centres = np.arange(half, T + half, block).clip(max=T - 1)
    chunk = max(1, _SWEEP_CHUNK_ELEMENTS // n)
    best, best_at, close = np.inf, None, []
    for c0 in range(0, centres.size, chunk):
        at = centres[c0:c0 + chunk]
        c_idx, i, j, _ = _sorted_sweep(np.swapaxes(q_all[:, at], 0, 1), margin, threshold)
        if c_idx.size == 0:
            continue
        # Every sample of each candidate's block: (P, B) distances.
        samples = (at[c_idx] - half)[:, None] + np.arange(block)[None, :]
        valid = (samples >= 0) & (samples < T)
        samples = samples.clip(0, T - 1)
        d = np.linalg.norm(q_all[i[:, None], samples] - q_all[j[:, None], samples], axis=-1)
        d = np.where(valid, d, np.inf)
        k = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[k] < best:
            best, best_at = float(d[k]), (int(i[k[0]]), int(j[k[0]]), int(samples[k]))
        hit = d < threshold
        if hit.any():
            p, b = np.nonzero(hit)
            close.append(np.stack([samples[p, b], i[p], j[p], d[p, b]], axis=1))
    if close:
        close = np.concatenate(close)
        # Blocks do not overlap, but the clipped last centre can repeat a sample: keep one each.
        close = np.unique(close, axis=0)
    return best, best_at, (close if len(close) else np.zeros((0, 4)))


def _collision_violations(findings: _Findings, t: np.ndarray, close: np.ndarray) -> None:
    if close.size == 0:
        return
    order = np.lexsort((close[:, 0], close[:, 2], close[:, 1]))
    close = close[order]
    pair_key = close[:, 1] * (close[:, 2].max() + 1) + close[:, 2]
    # A new interval starts at a new pair or a gap in the time index.
    new = np.ones(len(close), dtype=bool)
    new[1:] = (pair_key[1:] != pair_key[:-1]) | (close[1:, 0] != close[:-1, 0] + 1)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], len(close))
    for s, e in zip(starts, ends):
        i, j = int(close[s, 1]), int(close[s, 2])
        worst = float(close[s:e, 3].min())
        t0, t1 = float(t[int(close[s, 0])]), float(t[int(close[e - 1, 0])])
        findings.add(Violation("collision", (i, j), t0, t1, worst, 1.0,
                               f"drones {i} and {j} inside each other's envelope from {t0:.2f} s to "
                               f"{t1:.2f} s (scaled distance {worst:.3f} < 1)"))


def certify(trajectories: Trajectories, config: SwarmConfig, reference: Reference | None = None) -> SafetyReport:
    """Certify flown trajectories against the configuration's envelope, limits and arena, and
    (given ``reference``) against its beat waypoints.

    Args:
        trajectories: what is flown; sampled at its own rate when ≥ 100 Hz, else resampled.
        config: envelope (Θ = 2·radii), limits, arena.
        reference: the choreography's reference; enables the waypoint and deviation figures
            (NaN without it).

    Returns:
        A report: ``safe`` (to fly) iff no collision, speed, acceleration, thrust or arena
        violation was found; ``on_beat`` iff no beat waypoint was missed.

    Raises:
        SafetyInputError: trajectories that do not match the configuration or are not finite.
    """
    t = np.asarray(trajectories.t, dtype=float)
    pos, vel, acc = (np.asarray(a, dtype=float) for a in (trajectories.pos, trajectories.vel, trajectories.acc))
    n = config.n_drones
    if pos.ndim != 3 or pos.shape[0] != n or pos.shape[2] != 3 or vel.shape != pos.shape or acc.shape != pos.shape:
        raise SafetyInputError(f"trajectories: shapes {pos.shape}/{vel.shape}/{acc.shape} do not match "
                               f"({n}, T, 3) for the {n} drones of the configuration")
    if t.shape[0] != pos.shape[1] or t.shape[0] < 2 or np.any(np.diff(t) <= 0):
        raise SafetyInputError("trajectories: need at least two increasing sample times, one per sample")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel)) and np.all(np.isfinite(acc))):
        raise SafetyInputError("trajectories: contain non-finite values")
    rate = 1.0 / float(np.max(np.diff(t)))
    if rate < MIN_RATE_HZ * (1 - 1e-9):
        t, pos, vel, acc = _resample(t, pos, vel, acc, MIN_RATE_HZ)
        rate = MIN_RATE_HZ
    lim = config.limits
    findings = _Findings()
    h = np.diff(t)[None, :]

    chord = np.linalg.norm(np.diff(pos, axis=1), axis=-1) / h  # (N, T−1)
    speed = np.linalg.norm(vel, axis=-1)
    speed = np.maximum(speed, np.pad(chord, ((0, 0), (1, 0))))
    speed = np.maximum(speed, np.pad(chord, ((0, 0), (0, 1))))
    findings.per_drone("speed", t, speed, speed > lim.v_max * (1 + RELATIVE_TOLERANCE), lim.v_max, "max",
                       lambda d, v, a, b: f"drone {d} flies {v:.3f} m/s > {lim.v_max} m/s from {a:.2f} s to {b:.2f} s")

    accel = np.linalg.norm(acc, axis=-1)
    if t.size >= 3:
        h_mid = (h[:, 1:] + h[:, :-1]) / 2
        second = np.diff(np.diff(pos, axis=1) / h[..., None], axis=1) / h_mid[..., None]
        accel = np.maximum(accel, np.pad(np.linalg.norm(second, axis=-1), ((0, 0), (1, 1))))
    findings.per_drone("acceleration", t, accel, accel > lim.a_max * (1 + RELATIVE_TOLERANCE), lim.a_max, "max",
                       lambda d, v, a, b: f"drone {d} accelerates {v:.2f} m/s² > {lim.a_max} m/s² from {a:.2f} s to {b:.2f} s")

    thrust = np.linalg.norm(acc + np.array([0.0, 0.0, GRAVITY]), axis=-1)
    findings.per_drone("thrust", t, thrust, thrust > lim.thrust_max * (1 + RELATIVE_TOLERANCE), lim.thrust_max, "max",
                       lambda d, v, a, b: f"drone {d} needs thrust {v:.2f} m/s² > {lim.thrust_max:.2f} m/s² from {a:.2f} s to {b:.2f} s")
    findings.per_drone("thrust", t, thrust, thrust < lim.thrust_min * (1 - RELATIVE_TOLERANCE), lim.thrust_min, "min",
                       lambda d, v, a, b: f"drone {d} thrust {v:.2f} m/s² < {lim.thrust_min:.2f} m/s² (falling) from {a:.2f} s to {b:.2f} s")

    over = np.maximum(config.arena.lo - pos, pos - config.arena.hi).max(axis=-1)
    overshoot = max(0.0, float(over.max()))
    findings.per_drone("arena", t, over, over > ARENA_TOLERANCE_M, 0.0, "max",
                       lambda d, v, a, b: f"drone {d} leaves the arena by {v:.3f} m from {a:.2f} s to {b:.2f} s")

    theta = config.theta
    min_scaled, _, close = _pair_sweep(pos, theta, 1.0)
    _collision_violations(findings, t, close)
    min_metres, _, _ = _pair_sweep(pos, np.ones(3), 0.0)

    waypoint_error, deviation = float("nan"), float("nan")
    if reference is not None:
        waypoint_error, deviation = _reference_checks(findings, t, pos, reference)
    phases = {} if trajectories.phases is None else _ground_phases(t, pos, trajectories.phases, theta)

    violations, counts = findings.listed()
    return SafetyReport(
        safe=not any(counts.get(kind) for kind in FLIGHT_KINDS),
        on_beat=not any(counts.get(kind) for kind in BEAT_KINDS), counts=counts,
        sample_rate_hz=float(rate), min_scaled_distance=float(min_scaled),
        min_distance_m=float(min_metres), max_speed_mps=float(speed.max()),
        max_acceleration_mps2=float(accel.max()), min_thrust_mps2=float(thrust.min()),
        max_thrust_mps2=float(thrust.max()), arena_overshoot_m=overshoot,
        max_waypoint_error_m=waypoint_error, mean_deviation_m=deviation,
        violations=violations, violation_count=sum(counts.values()), phases=phases)


def _ground_phases(t: np.ndarray, pos: np.ndarray, phases: np.ndarray, theta: np.ndarray) -> dict[str, dict[str, float]]:
    """Take-off and landing on their own: the closest pair (scaled distance) and the smallest
    vertical gap between drones stacked within each other's horizontal envelope (the downwash
    case), in each phase (None: no pair, or none stacked). Their violations are found with the
    rest of the show's."""
    liftoff, airborne, landing, touchdown = (float(v) for v in phases)
    out = {}
    for name, (a, b) in (("take-off", (liftoff, airborne)), ("landing", (landing, touchdown))):
        window = (t >= a - 1e-9) & (t <= b + 1e-9)
        points = pos[:, window]
        closest, _, _ = _pair_sweep(points, theta, 0.0)
        horizontal = np.array([theta[0], theta[1], np.inf])
        _, _, stacked = _pair_sweep(points, horizontal, 1.0)
        gap = None  # no pair stacked
        if stacked.size:
            k, i, j = (stacked[:, c].astype(int) for c in range(3))
            gap = float(np.abs(points[i, k, 2] - points[j, k, 2]).min())
        out[name] = {"start_s": a, "end_s": b,
                     "min_scaled_distance": float(closest) if np.isfinite(closest) else None,
                     "min_vertical_gap_m": gap, "vertical_envelope_m": float(theta[2])}
    return out


def _sample(t: np.ndarray, pos: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Linear interpolation of (N, T, 3) positions at ``times`` (M,), clamped to the ends."""
    times = np.clip(times, t[0], t[-1])
    k = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 2)
    w = ((times - t[k]) / (t[k + 1] - t[k]))[None, :, None]
    return pos[:, k] * (1 - w) + pos[:, k + 1] * w


def beat_misses(t: np.ndarray, pos: np.ndarray, reference: Reference) -> np.ndarray:
    """How far (m) the flown positions ``pos`` (N, T, 3) at times ``t`` (T,) are from every
    waypoint of ``reference`` at its time, shape (N, W); 0 where a waypoint is not enforced."""
    flown = _sample(t, pos, np.asarray(reference.waypoint_times, dtype=float))
    miss = np.linalg.norm(flown - reference.waypoint_pos, axis=-1)
    return np.where(np.asarray(reference.waypoint_mask, dtype=bool), miss, 0.0)


def _reference_checks(findings: _Findings, t, pos, reference: Reference) -> tuple[float, float]:
    if reference.pos.shape[0] != pos.shape[0]:
        raise SafetyInputError(f"reference: {reference.pos.shape[0]} drones, trajectories: {pos.shape[0]}")
    error = 0.0
    if np.any(reference.waypoint_mask):
        miss = beat_misses(t, pos, reference)
        error = float(miss.max())
        for drone, w in np.argwhere(miss > WAYPOINT_TOLERANCE_M):
            at = float(reference.waypoint_times[w])
            value = float(miss[drone, w])
            beat = int(reference.waypoint_beats[w])
            what = f"beat {beat}" if beat >= 0 else (
                "the end of its take-off" if at < 0 else "its landing spot")
            findings.add(Violation("waypoint", (int(drone),), at, at, value, WAYPOINT_TOLERANCE_M,
                                   f"drone {drone} misses {what} at {at:.2f} s by {value:.3f} m > "
                                   f"{WAYPOINT_TOLERANCE_M} m"))
    flown_at_ref = _sample(t, pos, np.asarray(reference.t, dtype=float))
    deviation = float(np.linalg.norm(flown_at_ref - reference.pos, axis=-1).mean())
    return error, deviation
