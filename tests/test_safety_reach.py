"""The reach bound that lets the filter skip a solve as asked that cannot converge: it must never
skip one that could (sound), and it must catch the beats a drone plainly cannot make."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import swarmgpt.safety  # noqa: F401  (enables float64 in JAX)
from swarmgpt.config import SwarmConfig, arena_for
from swarmgpt.safety.flown import interpolation_weights
from swarmgpt.safety.problem import DEGREE, HorizonData, build_horizon, solver_settings
from swarmgpt.safety.solver import DroneProblem, solve, waypoints_out_of_reach

# A room large enough that only the speed limit (not the walls) decides what is reachable.
_CORNERS = np.array([[0.0, 0.0, 5.0], [40.0, 40.0, 10.0], [-40.0, -40.0, 0.0]])


def _setup():
    settings = solver_settings(SwarmConfig(positions=_CORNERS, arena=arena_for(_CORNERS)))
    # Enough iterations that a reachable beat converges: the bound is judged against them.
    settings = dataclasses.replace(settings, max_iterations=3000)
    data = HorizonData(*(jnp.asarray(a) for a in build_horizon(settings)))
    return settings, data


def _problem(settings, position, velocity, beat_s, target):
    """A drone at ``position`` flying at ``velocity`` (its previous plan: keep going), with one
    enforced waypoint ``target`` at ``beat_s`` from now and no neighbours."""
    K, W, dt = settings.horizon, settings.max_waypoints, settings.dt
    rows = np.zeros((W, K + 1))
    rows[0] = interpolation_weights(np.array([beat_s]), dt, K + 1)[0]
    targets = np.zeros((3, W))
    targets[:, 0] = target
    # A straight line has Bernstein coefficients on the line, evenly spaced.
    warm = position[:, None] + velocity[:, None] * np.linspace(0.0, (K - 1) * dt, DEGREE + 1)[None]
    return DroneProblem(
        x0=jnp.asarray(np.stack([position, velocity], 1)),
        pin=jnp.asarray(np.stack([position, velocity, np.zeros(3)], 1)),
        track=jnp.asarray(np.repeat(np.asarray(target)[:, None], K, 1)), wp_rows=jnp.asarray(rows),
        wp_target=jnp.asarray(targets), wp_mask=jnp.asarray(np.arange(W) == 0), wp_soft=jnp.zeros(W),
        nb_knots=jnp.zeros((1, 3, K + 1)), nb_mask=jnp.asarray([False]), warm=jnp.asarray(warm))


def _second_beat(settings, problem, beat_s, target):
    """``problem`` with a second enforced waypoint ``target`` at ``beat_s``."""
    rows, targets = np.array(problem.wp_rows), np.array(problem.wp_target)
    rows[1] = interpolation_weights(np.array([beat_s]), settings.dt, settings.horizon + 1)[0]
    targets[:, 1] = target
    return problem._replace(wp_rows=jnp.asarray(rows), wp_target=jnp.asarray(targets),
                            wp_mask=jnp.asarray(np.arange(settings.max_waypoints) < 2))


def _random_direction(rng):
    direction = rng.normal(size=3)
    return direction / np.linalg.norm(direction)


def test_no_waypoint_a_solve_can_meet_is_called_out_of_reach():
    """Random drones (position, speed up to 1.5 m/s, beat 0.26 … 6 s ahead, target up to twice
    the distance the speed limit allows, half of them with a second beat 0.3 … 2 s later, as far
    again): every solve that converges was called reachable, and the bound still catches most of
    those that cannot."""
    settings, data = _setup()
    solve_jit = jax.jit(lambda problem: solve(data, problem, settings))
    out_jit = jax.jit(lambda problem: waypoints_out_of_reach(data, problem, settings))
    rng = np.random.default_rng(7)
    converged, out = [], []
    for _ in range(80):
        position = np.array([0.0, 0.0, 5.0]) + rng.uniform(-1.0, 1.0, 3)
        velocity = rng.normal(size=3)
        velocity *= rng.uniform(0.0, 1.5) / np.linalg.norm(velocity)
        beat = rng.uniform(2.05 * settings.dt, (settings.horizon - 2) * settings.dt)
        target = (position + velocity * beat * rng.uniform(0.0, 1.0)
                  + _random_direction(rng) * rng.uniform(0.0, 2.0) * settings.v_max * beat)
        problem = _problem(settings, position, velocity, beat, target)
        gap = rng.uniform(0.3, 2.0)
        if rng.uniform() < 0.5 and beat + gap <= (settings.horizon - 2) * settings.dt:
            problem = _second_beat(settings, problem, beat + gap,
                                   target + _random_direction(rng) * rng.uniform(0.0, 2.0) * settings.v_max * gap)
        converged.append(bool(solve_jit(problem).converged))
        out.append(bool(jnp.any(out_jit(problem))))
    converged, out = np.array(converged), np.array(out)
    assert not np.any(converged & out), "a waypoint that a solve met was called out of reach"
    assert converged.sum() >= 10 and out.sum() >= 10
    assert out.sum() >= 0.6 * (~converged).sum()


def test_a_beat_beyond_the_speed_limit_is_out_of_reach_and_a_near_one_is_not():
    settings, data = _setup()
    here, still = np.array([0.0, 0.0, 5.0]), np.zeros(3)
    far = _problem(settings, here, still, 3.0, here + [settings.v_max * 3.0 + 0.2, 0.0, 0.0])
    assert np.asarray(waypoints_out_of_reach(data, far, settings)).tolist() == [True] + [False] * 5
    # Two beats each within reach from here, but too far apart for the time between them.
    both = _second_beat(settings, _problem(settings, here, still, 3.0, here + [1.0, 0.0, 0.0]), 3.5,
                        here - [1.0, 0.0, 0.0])
    out = np.asarray(waypoints_out_of_reach(data, both, settings))
    assert out.tolist() == [False, False, False, True, False, False]
    assert not bool(solve(data, both, settings).converged)
    near = _problem(settings, here, still, 3.0, here + [1.0, 0.5, 0.0])
    assert not np.any(np.asarray(waypoints_out_of_reach(data, near, settings)))
    assert bool(solve(data, near, settings).converged)
    # Momentum counts: flying away at 1.5 m/s, a beat 1 m behind in 1 s cannot be made.
    fleeing = _problem(settings, here, np.array([1.5, 0.0, 0.0]), 1.0, here - [1.0, 0.0, 0.0])
    assert bool(np.asarray(waypoints_out_of_reach(data, fleeing, settings))[0])
    # A slot that is not enforced is never out of reach.
    unmasked = far._replace(wp_mask=jnp.zeros(settings.max_waypoints, bool))
    assert not np.any(np.asarray(waypoints_out_of_reach(data, unmasked, settings)))


def test_the_filter_cuts_a_solve_short_whose_beat_is_out_of_reach():
    """Level 0 would spend every iteration failing; with the beat out of reach it only seeds
    level 1 (SEED_ITERATIONS), which converges."""
    from swarmgpt.safety.filter import SEED_ITERATIONS, _solve_with_fallbacks

    settings, data = _setup()
    settings = dataclasses.replace(settings, max_iterations=400)
    here = np.array([0.0, 0.0, 5.0])
    far = _problem(settings, here, np.zeros(3), 3.0, here + [settings.v_max * 3.0 + 0.2, 0.0, 0.0])
    result, level, spent, _ = _solve_with_fallbacks(data, settings, far, far.track)
    assert int(level) == 1 and bool(result.converged)
    assert SEED_ITERATIONS < int(spent) < settings.max_iterations
    asked = solve(data, far, settings)
    assert int(asked.iterations) == settings.max_iterations and not bool(asked.converged)
    # A beat in reach gets the whole budget: the same problem, 1 m away.
    near = far._replace(wp_target=far.wp_target.at[0, 0].set(here[0] + 1.0))
    result, level, spent, _ = _solve_with_fallbacks(data, settings, near, near.track)
    assert int(level) == 0 and bool(result.converged)


def test_a_lone_drone_that_missed_its_beat_asks_again_for_fewer_iterations():
    """From rest, a beat v_max·3 s − 0.8 m away in 3 s is out of reach (the acceleration limit
    rules it out) but the bound cannot prove it: the solve as asked spends its whole budget and
    the drone, alone, is flagged ``unreached``. Asked again at the next step it gets
    UNREACHED_ITERATIONS and falls back, still flying for the beat. A beat in reach still converges
    as asked within them, and a drone with a neighbour in its slots is never flagged (the
    neighbour may be what kept it from the beat)."""
    from swarmgpt.safety.filter import UNREACHED_ITERATIONS, _solve_with_fallbacks

    settings, data = _setup()
    settings = dataclasses.replace(settings, max_iterations=400)
    solve_jit = jax.jit(lambda problem, unreached: _solve_with_fallbacks(data, settings, problem, problem.track,
                                                                       False, unreached))
    here = np.array([0.0, 0.0, 5.0])
    late = _problem(settings, here, np.zeros(3), 3.0, here + [settings.v_max * 3.0 - 0.8, 0.0, 0.0])
    assert not np.any(np.asarray(waypoints_out_of_reach(data, late, settings)))
    result, level, spent, unreached = solve_jit(late, False)
    assert int(level) == 1 and bool(result.converged) and bool(unreached)
    assert int(spent) > settings.max_iterations
    again, level, spent_again, unreached = solve_jit(late, True)
    assert int(level) == 1 and bool(again.converged) and bool(unreached)
    assert int(spent_again) <= int(spent) - (settings.max_iterations - UNREACHED_ITERATIONS)
    # Still flying for the beat, 4.1 m away: 0.28 m short of it, 0.15 m with the whole budget as
    # a seed. Over a show the drone asks again every step; bench/suite.py measures the misses.
    miss = float(jnp.abs(again.knots @ late.wp_rows[0] - late.wp_target[:, 0]).max())
    assert miss < 0.1 * (settings.v_max * 3.0 - 0.8)
    near = late._replace(wp_target=late.wp_target.at[0, 0].set(here[0] + 1.0))
    result, level, spent, unreached = solve_jit(near, True)
    assert int(level) == 0 and bool(result.converged) and not bool(unreached)
    assert int(spent) <= UNREACHED_ITERATIONS
    far_neighbour = jnp.asarray(np.repeat((here + [0.0, 10.0, 0.0])[None, :, None], settings.horizon + 1, axis=2))
    crowded = late._replace(nb_knots=far_neighbour, nb_mask=jnp.asarray([True]))
    assert not bool(solve_jit(crowded, False)[3])


def test_a_horizon_too_short_for_the_bound_skips_nothing():
    """With horizon 8 the speed rows (9, of rank < 8) do not determine the plan: no bound, so
    even a beat 30 m away is left to the solver, as before the bound existed."""
    config = SwarmConfig(positions=_CORNERS, arena=arena_for(_CORNERS)).with_filter(horizon=8)
    settings = solver_settings(config)
    data = HorizonData(*(jnp.asarray(a) for a in build_horizon(settings)))
    assert not bool(data.reach_bounded)
    here = np.array([0.0, 0.0, 5.0])
    far = _problem(settings, here, np.zeros(3), 4 * settings.dt, here + [30.0, 0.0, 0.0])
    assert not np.any(np.asarray(waypoints_out_of_reach(data, far, settings)))
    assert bool(_setup()[1].reach_bounded)


def test_the_fallback_for_a_beat_out_of_reach_settles_quickly():
    """A beat 1.6x farther than the speed limit allows: the attempt as asked is cut short and the
    one with the beat softened into the cost settles. Started from the seed with the penalty at
    filter.FALLBACK_RHO_START it settles in 19–62 iterations here (mean 37.8); from ρ = 1 it took
    41–94 (mean 65.5), and with the limits penalised over one control step (the weights before
    problem.limit_penalty_weights) 84–138."""
    from swarmgpt.safety.filter import SEED_ITERATIONS, _attempt

    settings, data = _setup()
    settings = dataclasses.replace(settings, max_iterations=600)
    rng = np.random.default_rng(0)
    iterations = []
    for trial in range(6):
        direction = rng.normal(size=3) * np.array([1.0, 1.0, 0.2])
        direction /= np.linalg.norm(direction)
        velocity = rng.normal(size=3) * np.array([0.8, 0.8, 0.16])
        beat_s = 1.0 + 0.4 * trial
        start = np.array([0.0, 0.0, 5.0])
        problem = _problem(settings, start, velocity, beat_s, start + direction * 1.6 * 1.73 * beat_s)
        assert bool(jnp.any(waypoints_out_of_reach(data, problem, settings)))
        seed = _attempt(data, settings, problem, problem.track, 0, None, SEED_ITERATIONS)
        softened = _attempt(data, settings, problem, problem.track, 1, seed.zeta)
        assert bool(softened.converged)
        iterations.append(int(softened.iterations))
    assert np.mean(iterations) <= 50, iterations
