"""Piecewise Hermite polynomials fitted to densely sampled trajectories.

A piece between knots t_a and t_b matches the derivatives 0..m of the samples at both knots,
which fixes a polynomial of degree 2m + 1 (m = 3: degree 7 with p, v, a, j continuous at the
joins; m = 1: cubic with p, v continuous). Knots are placed greedily: each piece is made as long
as the fit stays within ``tol`` of every dense sample it spans.
"""

from __future__ import annotations

import dataclasses
import functools
from math import comb, factorial
from typing import Callable

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class Pieces:
    """A piecewise polynomial in local time.

    Attributes:
        start: start time of each piece, shape (P,), s.
        duration: duration of each piece, shape (P,), s.
        coeffs: coefficients lowest power first, in each piece's local time 0..duration,
            shape (P, degree + 1, D).
    """

    start: np.ndarray
    duration: np.ndarray
    coeffs: np.ndarray

    @property
    def n_pieces(self) -> int:
        return int(self.duration.shape[0])

    @property
    def end(self) -> float:
        return float(self.start[-1] + self.duration[-1])


@functools.lru_cache(maxsize=8)
def _hermite_inverse(order: int) -> np.ndarray:
    """Inverse of the map from polynomial coefficients on s ∈ [0, 1] (degree 2·order + 1) to
    the derivatives 0..order at s = 0 and s = 1."""
    n = 2 * order + 2
    system = np.zeros((n, n))
    for k in range(order + 1):
        system[k, k] = factorial(k)
        for j in range(k, n):
            system[order + 1 + k, j] = factorial(j) / factorial(j - k)
    return np.linalg.inv(system)


def hermite_coefficients(start: np.ndarray, end: np.ndarray, duration: float) -> np.ndarray:
    """Coefficients (lowest power first, local time in s) of the polynomial of degree 2m + 1
    matching derivatives 0..m at both ends.

    Args:
        start, end: derivatives 0..m at the two ends, shape (m + 1, D), SI units.
        duration: piece length, s.

    Returns:
        shape (2m + 2, D).
    """
    order = start.shape[0] - 1
    scale = duration ** np.arange(order + 1)[:, None]  # d^k/ds^k = T^k d^k/dt^k
    unit = _hermite_inverse(order) @ np.concatenate([start * scale, end * scale])
    return unit / duration ** np.arange(2 * order + 2)[:, None]


def polyval(coeffs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate coefficients (K, D), lowest power first, at local times ``t`` (S,): (S, D)."""
    out = np.zeros((t.size, coeffs.shape[1]))
    for c in coeffs[::-1]:
        out = out * t[:, None] + c
    return out


def derivative(coeffs: np.ndarray) -> np.ndarray:
    """Coefficients (K, D) of the time derivative, shape (K − 1, D)."""
    return coeffs[1:] * np.arange(1, coeffs.shape[0])[:, None]


def longest_prefix(a: int, last: int, accepts: Callable[[int], bool]) -> int:
    """The largest ``b`` in ``a + 1 .. last`` with ``accepts(b)``, assuming that once a span stops
    being accepted it stays so as it grows (``a + 1`` is always taken): doubling steps, then
    bisection between the last accepted and the first refused end."""
    good, step = a + 1, 1
    while good < last and accepts(min(a + 2 * step, last)):
        good, step = min(a + 2 * step, last), 2 * step
    bad = min(a + 2 * step, last + 1)
    while bad - good > 1:
        middle = (good + bad) // 2
        good, bad = (middle, bad) if accepts(middle) else (good, middle)
    return good


def fit(t: np.ndarray, derivatives: np.ndarray, tol: float, max_duration: float = np.inf,
        max_pieces: int | None = None) -> Pieces:
    """Fit a piecewise Hermite polynomial to dense samples.

    Args:
        t: sample times, shape (T,), s, strictly increasing.
        derivatives: value and derivatives 0..m at every sample, shape (m + 1, T, D); row 0 is
            what ``tol`` is measured on.
        tol: largest allowed Euclidean distance between the fit and any sample, same unit as
            row 0 (m for positions).
        max_duration: longest allowed piece, s.
        max_pieces: stop after this many pieces (None: fit to the end).

    Returns:
        the pieces; knots lie on sample times, the first at t[0], the last at t[-1] (or where
        ``max_pieces`` stopped). Greedy: the fit of ``t[:b + 1]`` is this fit's pieces up to
        ``t[b]``, the last one cut short there.
    """
    values = derivatives[0]
    last = t.size - 1

    def piece(a: int, b: int) -> np.ndarray:
        return hermite_coefficients(derivatives[:, a], derivatives[:, b], t[b] - t[a])

    def fits(a: int, b: int) -> bool:
        if t[b] - t[a] > max_duration:
            return False
        local = t[a:b + 1] - t[a]
        error = np.linalg.norm(polyval(piece(a, b), local) - values[a:b + 1], axis=-1)
        return bool(error.max() <= tol)

    starts, durations, coeffs = [], [], []
    a = 0
    while a < last and (max_pieces is None or len(starts) < max_pieces):
        # two neighbouring samples always fit: the ends are exact
        b = longest_prefix(a, last, lambda end: fits(a, end))
        starts.append(t[a])
        durations.append(t[b] - t[a])
        coeffs.append(piece(a, b))
        a = b
    return Pieces(np.array(starts), np.array(durations), np.array(coeffs))


def evaluate(pieces: Pieces, times: np.ndarray, derivative_order: int = 0) -> np.ndarray:
    """Evaluate the piecewise polynomial (or one of its derivatives) at ``times`` (S,), s.

    Times before the first piece or after the last are clamped to the ends.

    Returns:
        shape (S, D).
    """
    times = np.clip(np.asarray(times, dtype=float), pieces.start[0], pieces.end)
    index = np.clip(np.searchsorted(pieces.start, times, side="right") - 1, 0, pieces.n_pieces - 1)
    out = np.empty((times.size, pieces.coeffs.shape[2]))
    for p in np.unique(index):
        coeffs = pieces.coeffs[p]
        for _ in range(derivative_order):
            coeffs = derivative(coeffs)
        mask = index == p
        out[mask] = polyval(coeffs, times[mask] - pieces.start[p])
    return out


def halve(pieces: Pieces, index: int) -> Pieces:
    """The same curve with piece ``index`` cut at its middle into two exact halves."""
    coeffs, half = pieces.coeffs[index], pieces.duration[index] / 2
    degree = coeffs.shape[0] - 1
    # The second half in its own local time: c(τ + half) expanded in powers of τ.
    shift = np.array([[comb(j, k) * half ** (j - k) if j >= k else 0.0 for j in range(degree + 1)]
                      for k in range(degree + 1)])
    second = shift @ coeffs
    return Pieces(np.insert(pieces.start, index + 1, pieces.start[index] + half),
                  np.concatenate([pieces.duration[:index], [half, half], pieces.duration[index + 1:]]),
                  np.concatenate([pieces.coeffs[:index], [coeffs, second], pieces.coeffs[index + 1:]]))


def evaluate_float32(pieces: Pieces, times: np.ndarray) -> np.ndarray:
    """Positions (S, D) at ``times`` (S,) computed as a Crazyflie does: float32 coefficients
    and local times, Horner's rule in float32 (clamped to the ends like :func:`evaluate`)."""
    times = np.clip(np.asarray(times, dtype=float), pieces.start[0], pieces.end)
    index = np.clip(np.searchsorted(pieces.start, times, side="right") - 1, 0, pieces.n_pieces - 1)
    local = (times - pieces.start[index]).astype(np.float32)[:, None]
    coeffs = pieces.coeffs.astype(np.float32)
    out = np.zeros((times.size, coeffs.shape[2]), np.float32)
    for k in range(coeffs.shape[1] - 1, -1, -1):
        out = out * local + coeffs[index, k]
    return out.astype(float)
