"""Unit tests of the safety filter's parts: Bernstein basis, condensed model, flown quintic,
projections and one solver iteration against a dense numpy least-squares solve."""

from math import comb

import jax.numpy as jnp
import numpy as np
import pytest

import swarmgpt.safety  # noqa: F401  (enables float64 in JAX)
from swarmgpt.config import SwarmConfig, arena_for
from swarmgpt.safety import projections as proj
from swarmgpt.safety.bernstein import bernstein_matrix
from swarmgpt.safety.flown import dense_from_knots, interpolation_weights
from swarmgpt.safety.model import A_XY, B_XY, AxisModel, condensed_positions, crazyflie_models, rollout, unit_gain
from swarmgpt.safety.problem import DEGREE, build_horizon, family_operators, solver_settings
from swarmgpt.safety.solver import (DroneProblem, am_iteration, initial_iterate, penalty_weights, prepare, solve,
                                     split_families)


# --- Bernstein basis -----------------------------------------------------------------------------

@pytest.mark.parametrize("power", [0, 1, 3, 7, 10])
def test_bernstein_matrix_matches_monomials_and_their_derivatives(power):
    T = 6.125
    tau = np.linspace(0.0, T, 37)
    # τ^m = T^m s^m and s^m has Bernstein coefficients C(j, m) / C(n, m) (zero for j < m).
    coefficients = np.array([comb(j, power) / comb(DEGREE, power) for j in range(DEGREE + 1)]) * T**power
    for derivative in range(4):
        expected = np.zeros_like(tau) if derivative > power else (
            comb(power, derivative) * np.prod(np.arange(1, derivative + 1)) * tau ** (power - derivative))
        got = bernstein_matrix(DEGREE, tau, T, derivative) @ coefficients
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * T**power)


def test_bernstein_basis_is_a_partition_of_unity():
    tau = np.linspace(0, 2.0, 11)
    np.testing.assert_allclose(bernstein_matrix(DEGREE, tau, 2.0).sum(axis=1), 1.0)
    np.testing.assert_allclose(bernstein_matrix(DEGREE, tau, 2.0, 1).sum(axis=1), 0.0, atol=1e-12)


# --- closed-loop model ---------------------------------------------------------------------------

def test_condensed_positions_match_step_by_step_rollout():
    rng = np.random.default_rng(0)
    model = unit_gain(AxisModel(A_XY, B_XY))
    x0 = rng.normal(size=2)
    inputs = rng.normal(size=(12, 2))
    Sx, Su = condensed_positions(model, 12)
    np.testing.assert_allclose(Sx @ x0 + Su @ inputs.ravel(), rollout(model, x0, inputs)[:, 0], atol=1e-12)


def test_unit_gain_model_holds_still_anywhere_and_differs_little_from_identified():
    for model in crazyflie_models():
        for where in (-7.0, 0.0, 3.5):
            x = np.array([where, 0.0])
            np.testing.assert_allclose(model.A @ x + model.B @ np.array([where, 0.0]), x, atol=1e-12)
    identified = AxisModel(A_XY, B_XY)
    assert np.max(np.abs(unit_gain(identified).A - identified.A)) < 5e-3
    # The identified numbers themselves drift: hovering at x = 3 m is not a fixed point.
    drift = identified.A @ np.array([3.0, 0.0]) + identified.B @ np.array([3.0, 0.0]) - np.array([3.0, 0.0])
    assert abs(drift[1]) > 5e-3


def test_horizon_knots_equal_a_rollout_of_the_bernstein_reference():
    rng = np.random.default_rng(1)
    config = SwarmConfig(positions=np.zeros((1, 3)) + [0, 0, 1], arena=arena_for(np.array([[0, 0, 1.0]])))
    settings = solver_settings(config)
    data = build_horizon(settings)
    K, dt = settings.horizon, settings.dt
    T = (K - 1) * dt
    tau = np.arange(K) * dt
    for axis, model in enumerate(crazyflie_models()):
        eta, pin, x0 = rng.normal(size=8), rng.normal(size=3), rng.normal(size=2)
        zeta = data.pin_inverse @ pin + data.null @ eta
        # The pinned values are the reference's first three derivatives at τ = 0.
        for d in range(3):
            assert bernstein_matrix(DEGREE, np.zeros(1), T, d)[0] @ zeta == pytest.approx(pin[d])
        inputs = np.stack([bernstein_matrix(DEGREE, tau, T, 0) @ zeta, bernstein_matrix(DEGREE, tau, T, 1) @ zeta], 1)
        expected = rollout(model, x0, inputs)[:, 0]
        got = data.P_eta[axis] @ eta + data.P_pin[axis] @ pin + data.P_x0[axis] @ x0
        np.testing.assert_allclose(got, expected, atol=1e-10)


def test_shift_matrix_moves_the_polynomial_by_one_step():
    config = SwarmConfig(positions=np.array([[0, 0, 1.0]]), arena=arena_for(np.array([[0, 0, 1.0]])))
    settings = solver_settings(config)
    data = build_horizon(settings)
    T = (settings.horizon - 1) * settings.dt
    zeta = np.random.default_rng(2).normal(size=DEGREE + 1)
    tau = np.linspace(0, T - settings.dt, 9)
    np.testing.assert_allclose(bernstein_matrix(DEGREE, tau, T) @ (data.shift @ zeta),
                               bernstein_matrix(DEGREE, tau + settings.dt, T) @ zeta, atol=1e-9)


# --- the flown quintic ---------------------------------------------------------------------------

def _padded_knots(times):
    """Knots p_{−2} … p_{S+2} of a smooth test motion at ``times``, shape (1, S + 5, 3)."""
    return np.stack([np.sin(times), 0.3 * times**2, np.cos(2 * times)], axis=-1)[None]


def test_flown_quintic_is_c2_interpolates_knots_and_is_self_consistent():
    dt, per_step = 0.125, 13
    times = (np.arange(-2, 43)) * dt
    knots = _padded_knots(times)
    pos, vel, acc = dense_from_knots(knots, dt, per_step)
    np.testing.assert_allclose(pos[0, ::per_step], knots[0, 2:-2], atol=1e-12)
    h = dt / per_step
    # Velocity and acceleration are the derivatives of the position samples.
    np.testing.assert_allclose(np.gradient(pos[0], h, axis=0)[2:-2], vel[0, 2:-2], atol=2e-3)
    np.testing.assert_allclose(np.gradient(vel[0], h, axis=0)[2:-2], acc[0, 2:-2], atol=6e-2)
    # Acceleration is continuous across knots: no jump bigger than the motion's own change.
    jumps = np.abs(np.diff(acc[0], axis=0)).max()
    assert jumps < 0.1
    # And it is the motion's acceleration, not a wiggle around it (fourth-order differences).
    t = np.arange(pos.shape[1]) * h
    np.testing.assert_allclose(acc[0, :, 2], -4 * np.cos(2 * t), atol=0.05)
    # It follows the smooth motion closely.
    t = np.arange(pos.shape[1]) * h
    np.testing.assert_allclose(pos[0, :, 0], np.sin(t), atol=2e-3)


def test_flown_quintic_reproduces_a_parabola_exactly():
    dt = 0.125
    times = np.arange(-2, 13) * dt
    knots = np.stack([0.5 * 2.0 * times**2, times, np.ones_like(times)], axis=-1)[None]
    pos, vel, acc = dense_from_knots(knots, dt, 10)
    t = np.arange(pos.shape[1]) * dt / 10
    np.testing.assert_allclose(pos[0, :, 0], t**2, atol=1e-12)
    np.testing.assert_allclose(vel[0, :, 0], 2 * t, atol=1e-10)
    np.testing.assert_allclose(acc[0, :, 0], 2.0, atol=1e-8)


def test_interpolation_weights_agree_with_dense_samples():
    dt, per_step = 0.125, 13
    times = np.arange(-2, 31) * dt
    knots = _padded_knots(times)
    pos, _, _ = dense_from_knots(knots, dt, per_step)
    sample = np.array([26, 30, 200, 301])  # dense samples at t ≥ 2 dt, on and between knots
    times = sample * dt / per_step
    weights = interpolation_weights(times, dt, knots.shape[1] - 2)  # over knots p_0 … p_{S+2}
    np.testing.assert_allclose(weights @ knots[0, 2:], pos[0, sample], atol=1e-12)


# --- projections ---------------------------------------------------------------------------------

def test_ball_projection_is_nearest_point():
    """The speed and acceleration balls are shells of inner radius 0."""
    rng = np.random.default_rng(3)
    v = rng.normal(size=(200, 3)) * 3
    out = np.asarray(proj.project_annulus(v, 0.0, 1.5))
    n = np.linalg.norm(v, axis=1)
    assert np.all(np.linalg.norm(out, axis=1) <= 1.5 + 1e-12)
    np.testing.assert_allclose(out[n <= 1.5], v[n <= 1.5])
    np.testing.assert_allclose(np.linalg.norm(out - v, axis=1), np.maximum(n - 1.5, 0), atol=1e-12)


def test_annulus_projection_clips_the_norm_and_keeps_direction():
    v = np.array([[0, 0, 20.0], [0, 0, 1.0], [3.0, 0, 9.81], [0, 0, 0]])
    out = np.asarray(proj.project_annulus(v, 2.943, 14.715))
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), [14.715, 2.943, np.linalg.norm(v[2]), 2.943])
    np.testing.assert_allclose(out[0] / np.linalg.norm(out[0]), [0, 0, 1])
    np.testing.assert_allclose(out[3], [0, 0, 2.943])


def test_outside_ball_projection_is_nearest_without_swerve_and_turns_right_with_it():
    rng = np.random.default_rng(4)
    v = rng.normal(size=(200, 3))
    out = np.asarray(proj.project_outside_unit_ball(v))
    n = np.linalg.norm(v, axis=1)
    assert np.all(np.linalg.norm(out, axis=1) >= 1 - 1e-12)
    np.testing.assert_allclose(out[n >= 1], v[n >= 1])
    np.testing.assert_allclose(np.linalg.norm(out - v, axis=1), np.maximum(1 - n, 0), atol=1e-12)
    head_on = np.array([[-0.5, 0.0, 0.0]])
    swerved = np.asarray(proj.project_outside_unit_ball(head_on, 0.2))[0]
    assert np.linalg.norm(swerved) == pytest.approx(1.0)
    assert swerved[1] < 0  # e_z × (−x) = −y
    # The partner sees the opposite vector and swerves to the opposite side.
    assert np.asarray(proj.project_outside_unit_ball(-head_on, 0.2))[0][1] > 0


def test_box_projection_clips():
    out = np.asarray(proj.project_box(np.array([[-5.0, 0.0, 9.0]]), np.array([-1, -1, 0.1]), np.array([1, 1, 2.5])))
    np.testing.assert_allclose(out, [[-1, 0, 2.5]])


# --- one solver iteration against numpy ------------------------------------------------------------

def test_one_am_iteration_equals_a_dense_least_squares_solve():
    rng = np.random.default_rng(5)
    start = np.array([[0.0, 0.0, 1.0]])
    config = SwarmConfig(positions=start, arena=arena_for(start))
    settings = solver_settings(config)
    data_np = build_horizon(settings)
    data = type(data_np)(*(jnp.asarray(a) for a in data_np))
    K, dt, W, M = settings.horizon, settings.dt, settings.max_waypoints, 2
    wp_rows = interpolation_weights(np.array([1.3, 2.9, 0.0])[:W] + 2 * dt, dt, K + 1)
    problem = DroneProblem(
        x0=jnp.asarray(rng.normal(size=(3, 2)) * 0.2 + np.array([[0, 0], [0, 0], [1, 0]])),
        pin=jnp.asarray(rng.normal(size=(3, 3)) * 0.1 + np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0]])),
        track=jnp.asarray(rng.normal(size=(3, K)) + np.array([[0], [0], [1.0]])),
        wp_rows=jnp.asarray(wp_rows), wp_target=jnp.asarray(rng.normal(size=(3, W))),
        wp_mask=jnp.asarray(np.array([True, True, False])), wp_soft=jnp.zeros(3, bool),
        nb_knots=jnp.asarray(rng.normal(size=(M, 3, K + 1)) * 0.5 + np.array([0, 0, 1.0])[None, :, None]),
        nb_mask=jnp.asarray(np.array([True, False])),
        warm=jnp.asarray(rng.normal(size=(3, DEGREE + 1)) * 0.3))
    ctx = prepare(data, problem, settings)
    it0 = initial_iterate(data, problem, settings, ctx)
    it1 = am_iteration(data, problem, settings, ctx, it0)

    # Dense numpy: stack every weighted row and solve one least-squares problem per axis.
    ops = family_operators(K, dt, settings.subsamples)
    T = (K - 1) * dt
    W2 = bernstein_matrix(DEGREE, np.arange(K) * dt, T, 2)
    weights = penalty_weights(settings)
    rho = settings.rho_start
    gravity = np.array([0, 0, 9.81])
    theta = np.asarray(settings.theta)
    for a in range(3):
        Pe = data_np.P_eta[a]
        off = data_np.P_pin[a] @ np.asarray(problem.pin[a]) + data_np.P_x0[a] @ np.asarray(problem.x0[a])
        zeta_pin = data_np.pin_inverse @ np.asarray(problem.pin[a])
        rows, rhs = [], []

        def add(G, target, weight):
            rows.append(np.sqrt(weight) * G)
            rhs.append(np.sqrt(weight) * target)

        add(ops["track"] @ Pe, np.asarray(problem.track[a]) - off[1:], settings.w_track)
        add(ops["smooth"] @ Pe, -ops["smooth"] @ off, settings.w_smooth)
        add(W2 @ data_np.null, -W2 @ zeta_pin, settings.w_input)
        aux = split_families(data, problem, it0.aux)
        add(ops["position"] @ Pe, np.asarray(aux.box[a]) - ops["position"] @ off, rho * weights.box)
        add(ops["velocity"] @ Pe, np.asarray(aux.speed[a]) - ops["velocity"] @ off, rho * weights.speed)
        add(ops["acceleration"] @ Pe, np.asarray(aux.accel[a]) - ops["acceleration"] @ off, rho * weights.accel)
        add(ops["acceleration"] @ Pe, np.asarray(aux.thrust[a]) - gravity[a] - ops["acceleration"] @ off,
            rho * weights.thrust)
        wp_G = wp_rows[:2] @ Pe
        add(wp_G, np.asarray(problem.wp_target[a, :2]) - wp_rows[:2] @ off, rho * weights.waypoint)
        nb = ops["position"] @ np.asarray(problem.nb_knots[0, a])
        add(ops["position"] @ Pe / theta[a],
            np.asarray(aux.collision[0, a]) - (ops["position"] @ off - nb) / theta[a], rho * weights.collision)
        eta, *_ = np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)
        np.testing.assert_allclose(np.asarray(it1.eta[a]), eta, rtol=1e-7, atol=1e-8)


def test_the_solver_iteration_loop_compiles_as_one_kernel():
    """swarmgpt raises XLA's small-loop threshold (swarmgpt.XLA_SMALL_LOOP_BYTES) so that the
    solver's while loop runs as one compiled kernel (bench/xla_loops.py: 16 % less time per
    iteration): a library call in the loop body (LAPACK, say) would quietly undo it."""
    import jax

    _, settings, data = _two_drones()
    problem = _hover_problem(settings, [0.0, 0.0, 1.0], [0.0, 2.0, 1.0])
    compiled = jax.jit(lambda p: solve(data, p, settings).zeta).lower(problem).compile().as_text()
    assert 'xla_cpu_small_call="true"' in compiled


# --- Fallbacks -----------------------------------------------------------------------------------

def _hover_problem(settings, position, neighbour):
    """A drone hovering at ``position`` (its previous plan: stay), asked to fly 30 m in x (too far
    to be feasible: the speed limit binds) through the first waypoint slot, with one neighbour
    hovering at ``neighbour``."""
    K, W = settings.horizon, settings.max_waypoints
    p = np.asarray(position, dtype=float)
    wp_rows = np.zeros((W, K + 1))
    wp_rows[0, K - 3] = 1.0
    target = np.zeros((3, W))
    target[:, 0] = p + [30.0, 0.0, 0.0]
    return DroneProblem(
        x0=jnp.asarray(np.stack([p, np.zeros(3)], axis=1)),
        pin=jnp.asarray(np.stack([p, np.zeros(3), np.zeros(3)], axis=1)),
        track=jnp.asarray(np.repeat((p + [30.0, 0.0, 0.0])[:, None], K, axis=1)),
        wp_rows=jnp.asarray(wp_rows), wp_target=jnp.asarray(target),
        wp_mask=jnp.asarray(np.arange(W) == 0), wp_soft=jnp.zeros(W),
        nb_knots=jnp.asarray(np.repeat(np.asarray(neighbour, float)[None, :, None], K + 1, axis=2)),
        nb_mask=jnp.asarray(np.array([True])),
        warm=jnp.asarray(np.repeat(p[:, None], DEGREE + 1, axis=1)))


def _two_drones():
    """Two drones 2 m apart at 1 m height: their starts (2, 3), solver settings and horizon data."""
    start = np.array([[0.0, 0.0, 1.0], [0.0, 2.0, 1.0]])
    settings = solver_settings(SwarmConfig(positions=start, arena=arena_for(start)))
    return start, settings, type(build_horizon(settings))(*(jnp.asarray(a) for a in build_horizon(settings)))


def test_a_drone_that_finds_no_new_plan_keeps_its_previous_one():
    """The other drones planned around a drone's previous plan, so an attempt that cannot improve
    on it returns it (the warm start is the first "best iterate") rather than an unchecked one."""
    import dataclasses

    from swarmgpt.safety.filter import _solve_with_fallbacks
    from swarmgpt.safety.solver import solve

    start, settings, data = _two_drones()
    problem = _hover_problem(settings, start[0], start[1])
    # One iteration cannot reach the beat, nor pull towards it within the limits: the soft
    # fallback returns the previous plan (the same polynomial, the hover it flies).
    rushed = dataclasses.replace(settings, max_iterations=1)
    result, level, _, _ = _solve_with_fallbacks(data, rushed, problem, problem.track)
    assert int(level) == 1 and bool(result.converged)
    np.testing.assert_allclose(np.asarray(result.zeta), np.asarray(problem.warm), atol=1e-12)
    np.testing.assert_allclose(np.asarray(result.knots), np.repeat(start[0][:, None], settings.horizon + 1, 1),
                               atol=1e-9)
    # Given the iterations, it leaves for the beat instead.
    moving = solve(data, problem._replace(wp_mask=jnp.zeros(settings.max_waypoints, bool)), settings)
    assert bool(moving.converged) and float(moving.knots[0, -1]) > start[0, 0] + 1.0
    # A previous plan that a neighbour now sits on is not passed off as feasible.
    blocked = _hover_problem(settings, start[0], start[0] + [0.1, 0.0, 0.0])
    result, level, _, _ = _solve_with_fallbacks(data, rushed, blocked, blocked.track)
    assert not bool(result.converged) and float(result.residuals[5]) > 1.0


def test_a_drone_stuck_at_the_last_step_spends_fewer_iterations_and_still_gets_free():
    """Blocked (a neighbour sits on it), a drone's solve as asked runs its 600 iterations and each
    fallback stops once it has stalled (``stall_iterations`` with ρ at its maximum, which a
    fallback reaches from FALLBACK_RHO_START); a drone that kept its previous plan at the last step
    gets filter.STUCK_ITERATIONS per attempt, 4 × 60; free again, its first attempt converges as
    before."""
    import math

    from swarmgpt.safety.filter import FALLBACK_HOLD, FALLBACK_RHO_START, STUCK_ITERATIONS, _solve_with_fallbacks

    start, settings, data = _two_drones()
    no_beat = jnp.zeros(settings.max_waypoints, bool)
    blocked = _hover_problem(settings, start[0], start[0] + [0.1, 0.0, 0.0])._replace(wp_mask=no_beat)
    result, _, spent, _ = _solve_with_fallbacks(data, settings, blocked, blocked.track, jnp.asarray(False))
    ramp = math.ceil(math.log(settings.rho_max / FALLBACK_RHO_START) / math.log(settings.rho_growth))
    per_fallback, rest = divmod(int(spent) - settings.max_iterations, FALLBACK_HOLD)
    assert not bool(result.converged) and rest == 0
    assert settings.stall_iterations <= per_fallback <= settings.stall_iterations + ramp + 1
    result, _, spent, _ = _solve_with_fallbacks(data, settings, blocked, blocked.track, jnp.asarray(True))
    assert not bool(result.converged) and int(spent) == (FALLBACK_HOLD + 1) * STUCK_ITERATIONS
    free = _hover_problem(settings, start[0], start[1])._replace(wp_mask=no_beat)
    result, level, spent, _ = _solve_with_fallbacks(data, settings, free, free.track, jnp.asarray(True))
    assert bool(result.converged) and int(level) == 0 and int(spent) <= STUCK_ITERATIONS


def test_a_solve_stops_where_it_has_stalled_and_not_while_it_progresses():
    """Given a patience, a solve with ρ at its maximum and no 10 % gain in that many iterations
    stops (the blocked drone's plan cannot get clear); without one it runs its budget; a solve
    that converges is not cut short."""
    from swarmgpt.safety.solver import solve

    start, settings, data = _two_drones()
    no_beat = jnp.zeros(settings.max_waypoints, bool)
    blocked = _hover_problem(settings, start[0], start[0] + [0.1, 0.0, 0.0])._replace(wp_mask=no_beat)
    patient = solve(data, blocked, settings)
    stalled = solve(data, blocked, settings, patience=settings.stall_iterations)
    assert int(patient.iterations) == settings.max_iterations and not bool(patient.converged)
    assert settings.stall_iterations < int(stalled.iterations) < settings.max_iterations
    # Its best iterate is no worse for stopping: the score stalled.
    assert float(stalled.score) <= float(patient.score) / settings.stall_progress
    free = _hover_problem(settings, start[0], start[1])._replace(wp_mask=no_beat)
    uncut, cut = solve(data, free, settings), solve(data, free, settings, patience=settings.stall_iterations)
    assert bool(cut.converged) and int(cut.iterations) == int(uncut.iterations)


def test_a_filter_step_returns_a_state_of_the_types_it_was_given():
    """The step's output state has the shapes, dtypes and weak types of the initial state, so
    the jitted step compiles once per show, not twice (a weakly typed flag recompiled it: 6 s
    at 200 drones)."""
    import jax

    from swarmgpt.safety.filter import _filter_step_jit, _step_inputs_builder, initial_state
    from swarmgpt.safety.problem import HorizonData
    from swarmgpt.safety.scenes import antipodal_swap

    reference = antipodal_swap(3, 0.7, 1.2, 2.0)
    start = np.asarray(reference.pos[:, 0], float)
    settings = solver_settings(SwarmConfig(positions=start, arena=arena_for(start)))
    data = HorizonData(*(jnp.asarray(a) for a in build_horizon(settings)))
    inputs_at, _ = _step_inputs_builder(reference, np.asarray(reference.pos, float), settings)
    state = initial_state(data, start, inputs_at(0).track)
    after, _ = _filter_step_jit(data, settings, state, inputs_at(0))
    for field, before, now in zip(state._fields, state, after):
        assert jax.typeof(now) == jax.typeof(before), field
        assert jax.typeof(now).weak_type == jax.typeof(before).weak_type, field
