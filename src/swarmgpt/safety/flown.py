"""What a drone flies between control steps: a C² quintic through its predicted positions.

The identified model advances position by dt·v_k per step, so its velocity state is an interval
average rather than the derivative at the knot; a quintic Hermite through those (p, v) pairs would
have to wiggle to honour both. Instead velocity and acceleration at each knot are fourth-order
central differences of the predicted positions,

    v_k = (p_{k−2} − 8 p_{k−1} + 8 p_{k+1} − p_{k+2}) / 12dt,
    a_k = (−p_{k−2} + 16 p_{k−1} − 30 p_k + 16 p_{k+1} − p_{k+2}) / 12dt²,

and each interval [t_k, t_{k+1}] is the quintic with those end values. (Three-point differences
err by dt²/6 times the jerk in velocity, which the quintic turns into accelerations wiggling by
~0.5 m/s² inside each interval; these err by O(dt⁴).) The result is C², agrees
with the model's positions at every knot, and is linear in the knot positions: the filter uses the
same weights (:func:`interpolation_weights`) to put beat waypoints exactly where they are flown.
"""

from __future__ import annotations

import numpy as np


def _quintic_hermite_basis(s: np.ndarray, derivative: int) -> np.ndarray:
    """The six quintic Hermite basis functions (p0, dt·v0, dt²·a0, dt²·a1, dt·v1, p1) at s ∈ [0, 1],
    differentiated ``derivative`` times with respect to s. Shape (len(s), 6)."""
    # Monomial coefficients (s^0 … s^5) of each basis function.
    coefficients = np.array([
        [1, 0, 0, -10, 15, -6],
        [0, 1, 0, -6, 8, -3],
        [0, 0, 0.5, -1.5, 1.5, -0.5],
        [0, 0, 0, 0.5, -1, 0.5],
        [0, 0, 0, -4, 7, -3],
        [0, 0, 0, 10, -15, 6],
    ], dtype=float)
    poly = np.polynomial.polynomial
    derived = np.stack([poly.polyder(c, derivative) if derivative else c for c in coefficients])
    return np.stack([poly.polyval(s, c) for c in derived], axis=-1)


#: Knots on each side of a knot that its differences use.
STENCIL_HALF_WIDTH = 2
#: Fourth-order central differences over p_{k−2} … p_{k+2} (times dt and dt²).
VELOCITY_STENCIL = np.array([1, -8, 0, 8, -1]) / 12.0
ACCELERATION_STENCIL = np.array([-1, 16, -30, 16, -1]) / 12.0
#: Central differences as a map from the six knots p_{k−2} … p_{k+3} to the six Hermite data of
#: interval [k, k+1]: (p_k, dt v_k, dt² a_k, dt² a_{k+1}, dt v_{k+1}, p_{k+1}).
_KNOTS_TO_HERMITE = np.array([
    [0, 0, 12, 0, 0, 0],
    [1, -8, 0, 8, -1, 0],
    [-1, 16, -30, 16, -1, 0],
    [0, -1, 16, -30, 16, -1],
    [0, 1, -8, 0, 8, -1],
    [0, 0, 0, 12, 0, 0],
], dtype=float) / 12.0
_WINDOW = np.arange(-STENCIL_HALF_WIDTH, STENCIL_HALF_WIDTH + 2)  # knot offsets of one interval


def segment_weights(fraction: np.ndarray, dt: float, derivative: int = 0) -> np.ndarray:
    """Weights of the six knots p_{k−2} … p_{k+3} in the flown value at t = t_k + fraction·dt.

    Args:
        fraction: position inside the interval, shape (M,), in [0, 1].
        dt: control step, s.
        derivative: 0 position, 1 velocity, 2 acceleration (weights then carry 1/s^d).

    Returns:
        weights, shape (M, 6).
    """
    basis = _quintic_hermite_basis(np.asarray(fraction, dtype=float), derivative)
    return basis @ _KNOTS_TO_HERMITE / dt**derivative


def interpolation_weights(times: np.ndarray, dt: float, n_knots: int) -> np.ndarray:
    """Weights over knots p_0 … p_{n−1} (at t = i·dt) of the flown position at ``times``.

    Every time must lie in [2·dt, (n − 3)·dt] so that all six knots of its interval exist.

    Args:
        times: shape (M,), s, relative to knot 0.
        dt: control step, s.
        n_knots: number of knots n.

    Returns:
        weights, shape (M, n): ``weights @ knots`` is the flown position at each time.
    """
    times = np.asarray(times, dtype=float)
    h = STENCIL_HALF_WIDTH
    segment = np.clip(np.floor(times / dt + 1e-9).astype(int), h, n_knots - h - 2)
    fraction = times / dt - segment
    out = np.zeros((times.shape[0], n_knots))
    rows = np.arange(times.shape[0])[:, None]
    out[rows, segment[:, None] + _WINDOW[None, :]] = segment_weights(fraction, dt)
    return out


def dense_from_knots(knots: np.ndarray, dt: float, samples_per_step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample the flown quintic of every drone densely.

    Args:
        knots: positions p_{−2}, …, p_S, …, p_{S+2} per drone, shape (N, S + 5, 3), m (two
            padding knots at each end provide the end differences).
        dt: control step, s.
        samples_per_step: dense samples per control step (dense rate = samples_per_step / dt).

    Returns:
        pos, vel, acc at t = 0, dt/samples_per_step, …, S·dt, each shape (N, S·samples_per_step + 1, 3).
    """
    width = _WINDOW.size
    n_intervals = knots.shape[1] - width + 1
    fraction = np.arange(samples_per_step) / samples_per_step
    # Windows of six knots (p_{k−2} … p_{k+3}) for every interval k = 0 … S−1.
    windows = np.stack([knots[:, m:m + n_intervals] for m in range(width)], axis=2)  # (N, S, 6, 3)
    out = []
    for derivative in range(3):
        weights = segment_weights(fraction, dt, derivative)  # (F, 6)
        values = np.einsum("fm,nsmc->nsfc", weights, windows).reshape(knots.shape[0], -1, 3)
        last = np.einsum("m,nmc->nc", segment_weights(np.ones(1), dt, derivative)[0], windows[:, -1])
        out.append(np.concatenate([values, last[:, None]], axis=1))
    return out[0], out[1], out[2]


def sample_fractions(subsamples: int) -> np.ndarray:
    """Where in each interval the filter constrains the flown motion: j / subsamples, j = 0 … n−1
    (fraction 0 is the knot itself). Shape (subsamples,)."""
    return np.arange(int(subsamples)) / int(subsamples)


def overshoot_bound(derivative: int, dt: float, subsamples: int, speed_bound: float, accel_bound: float,
                    span: int = 3, n_eval: int = 16) -> float:
    """How far the flown value can leave the chord between two neighbouring constrained samples.

    The filter constrains speed and acceleration of the flown quintic only at the samples
    :func:`sample_fractions` of every interval. Between two of them (dt/subsamples apart) the
    flown position, velocity or acceleration (``derivative`` 0, 1, 2) differs from the straight
    line between its two sample values by at most the returned amount, for every knot sequence
    whose samples in the ``span`` intervals on each side satisfy ‖v‖ ≤ ``speed_bound`` and
    ‖a‖ ≤ ``accel_bound``. It is the optimum of a linear programme per evaluation point over the
    knots (per component: ‖x‖ = max over unit u of u·x, and u·x obeys the component bounds), so
    it is a bound, derived from the interpolation weights, not a measurement.

    Args:
        derivative: 0 position (m), 1 velocity (m/s), 2 acceleration (m/s²).
        dt: control step, s.
        subsamples: constrained samples per interval.
        speed_bound: m/s. accel_bound: m/s².
        span: intervals on each side whose samples are constrained (more only tightens it).
        n_eval: evaluation points inside each sub-interval of one interval (every interval is
            alike up to a shift of the knots).

    Returns:
        the bound, in the units of ``derivative``.
    """
    from scipy.optimize import linprog

    n = int(subsamples)
    offsets = np.arange(-span - STENCIL_HALF_WIDTH, span + STENCIL_HALF_WIDTH + 2)
    n_knots = offsets.size
    fractions = np.append(sample_fractions(n), 1.0)

    def rows(interval: int, fraction: np.ndarray, d: int) -> np.ndarray:
        out = np.zeros((fraction.size, n_knots))
        first = int(np.flatnonzero(offsets == interval - STENCIL_HALF_WIDTH)[0])
        out[:, first:first + _WINDOW.size] = segment_weights(fraction, dt, d)
        return out

    limits, bounds = [], []
    for interval in range(-span, span + 1):
        for d, bound in ((1, speed_bound), (2, accel_bound)):
            w = rows(interval, fractions, d)
            limits += [w, -w]
            bounds += [np.full(2 * w.shape[0], bound)]
    A_ub, b_ub = np.vstack(limits), np.concatenate(bounds)
    pin_origin = (offsets == 0).astype(float)[None]  # positions are translation-invariant
    worst = 0.0
    for j in range(n):  # every sub-interval of interval 0
        a, b = fractions[j], fractions[j + 1]
        inside = a + (b - a) * (np.arange(n_eval) + 0.5) / n_eval
        ends = rows(0, np.array([a, b]), derivative)
        for s, value in zip(inside, rows(0, inside, derivative)):
            share = (s - a) / (b - a)
            gap = value - (1 - share) * ends[0] - share * ends[1]
            result = linprog(-gap, A_ub=A_ub, b_ub=b_ub, A_eq=pin_origin, b_eq=[0.0], bounds=(None, None))
            if result.status != 0:
                raise RuntimeError(f"overshoot_bound: linear programme failed ({result.message})")
            worst = max(worst, -float(result.fun))
    return worst
