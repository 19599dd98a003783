"""The filter's margins come from the interpolation: what the flown quintic can add between the
samples the filter constrains is bounded, and the bounds keep the dense motion within the limits."""

import numpy as np
import pytest

from swarmgpt.config import SwarmConfig, arena_for
from swarmgpt.safety.flown import dense_from_knots, overshoot_bound, sample_fractions, segment_weights
from swarmgpt.safety.problem import MAX_THETA_INFLATION, SolverSettings, derived_margins, solver_settings

DT = 0.125


def _sample_values(knots: np.ndarray, subsamples: int, derivative: int) -> np.ndarray:
    """Flown values at the constrained samples of every interval whose six knots exist, 1-D knots."""
    w = segment_weights(sample_fractions(subsamples), DT, derivative)  # (n, 6)
    windows = np.lib.stride_tricks.sliding_window_view(knots, 6)  # (intervals, 6)
    return windows @ w.T  # (intervals, n)


@pytest.mark.parametrize("subsamples", [2, 3])
def test_overshoot_bound_covers_random_knot_sequences(subsamples):
    """Random knot sequences scaled until their samples meet the speed/acceleration bounds never
    leave the chord between two samples by more than the bound (position and velocity)."""
    v_bound, a_bound = 1.6, 6.0
    bounds = {d: overshoot_bound(d, DT, subsamples, v_bound, a_bound) for d in (0, 1)}
    rng = np.random.default_rng(0)
    worst = {0: 0.0, 1: 0.0}
    for trial in range(300):
        roughness = rng.choice([0.0, 1.0, 3.0])
        knots = np.cumsum(np.cumsum(rng.normal(size=40))) * 0.01 + roughness * 0.01 * rng.normal(size=40)
        v = _sample_values(knots, subsamples, 1)
        a = _sample_values(knots, subsamples, 2)
        knots = knots * min(v_bound / np.abs(v).max(), a_bound / np.abs(a).max())
        padded = np.stack([knots, np.zeros_like(knots), np.zeros_like(knots)], axis=-1)[None]
        per = 12 * subsamples
        dense = dense_from_knots(padded, DT, per)
        # Only the intervals whose constrained neighbourhood (3 on each side) exists are bounded.
        for d in (0, 1):
            values = dense[d][0, :, 0]
            inner = values[3 * per:-(4 * per)]
            pieces = inner[:(inner.size - 1) // 12 * 12 + 1]
            for start in range(0, pieces.size - 12, 12):
                segment = pieces[start:start + 13]
                chord = np.linspace(segment[0], segment[-1], 13)
                worst[d] = max(worst[d], float(np.abs(segment - chord).max()))
    for d in (0, 1):
        assert worst[d] <= bounds[d] + 1e-9, (d, worst[d], bounds[d])
    # The bound is not vacuous: with samples at the knots and between them, the flown speed can
    # add little (a knot-only sampling allows 0.5 m/s).
    assert bounds[1] < 0.1
    assert overshoot_bound(1, DT, 1, v_bound, a_bound) > 0.4


def test_derived_margins_keep_speed_room_and_separation():
    v_max, theta_min = 1.73, 0.25
    s = SolverSettings
    m = derived_margins(DT, v_max, 5.95, theta_min, s.tol_speed, s.tol_accel, s.tol_box, s.tol_collision)
    # Speed: a sample at the bound plus its tolerance plus the interpolation's excess stays within.
    excess = overshoot_bound(1, DT, m.subsamples, m.v_knot + s.tol_speed, 5.95 + s.tol_accel)
    assert m.v_knot + s.tol_speed + excess <= v_max
    assert m.theta_inflation <= MAX_THETA_INFLATION
    # Separation: two drones within v_max, their scaled offset at two samples h apart outside
    # rho = inflation (1 - tol); the worst chord between them (tangent to the ball, as long as
    # the speeds allow) stays >= 1 after the curve's own deviation.
    h = DT / m.subsamples
    rho = m.theta_inflation * (1 - s.tol_collision)
    half_chord = h * v_max / theta_min
    deviation = 2 * m.position_overshoot / theta_min
    rng = np.random.default_rng(1)
    for _ in range(2000):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        tangent = np.cross(direction, rng.normal(size=3))
        tangent /= np.linalg.norm(tangent)
        centre = direction * np.sqrt(max(rho**2 - half_chord**2, 0.0)) * rng.uniform(1.0, 1.5)
        a, b = centre - half_chord * tangent, centre + half_chord * tangent
        if min(np.linalg.norm(a), np.linalg.norm(b)) < rho:
            continue
        chord = a[None] + np.linspace(0, 1, 201)[:, None] * (b - a)[None]
        assert np.linalg.norm(chord, axis=1).min() - deviation >= 1.0 - 1e-9


def test_small_envelopes_get_more_samples_not_a_bigger_envelope():
    start = np.array([[0.0, 0.0, 1.0]])
    default = solver_settings(SwarmConfig(positions=start, arena=arena_for(start)))
    small = solver_settings(SwarmConfig(positions=start, arena=arena_for(start), radii=(0.075, 0.075, 0.18)))
    assert default.subsamples == 2 and small.subsamples == 3
    for settings, radius in ((default, 0.125), (small, 0.075)):
        assert settings.theta[0] / (2 * radius) <= MAX_THETA_INFLATION
        assert settings.v_max < 1.73 and settings.box_lo[2] > arena_for(start).min[2]
