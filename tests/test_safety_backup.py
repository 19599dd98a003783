"""The backup plan (safety/backup.py): a smooth stop, time-consistent under the filter's shift,
and the filter's invariant that every pair of backups stays clear at every step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import swarmgpt.safety  # noqa: F401  (enables float64 in JAX)
from swarmgpt.config import SwarmConfig, arena_for
from swarmgpt.safety import backup as backups
from swarmgpt.safety.problem import HorizonData, build_horizon, solver_settings
from swarmgpt.safety.scenes import antipodal_swap, grid


def _setup(positions):
    settings = solver_settings(SwarmConfig(positions=positions, arena=arena_for(positions)))
    return settings, HorizonData(*(jnp.asarray(a) for a in build_horizon(settings)))


def _random_plan(data, rng, pin):
    """A plan (3, 11) that meets the pinned values ``pin`` (3, 3), with a random free part."""
    pinned = np.einsum("zp,ap->az", np.asarray(data.pin_inverse), pin)
    return jnp.asarray(pinned + rng.normal(scale=0.3, size=(3, data.null.shape[1])) @ np.asarray(data.null).T)


@pytest.mark.parametrize("velocity", [(0.0, 0.0, 0.0), (1.7, 0.0, 0.0), (0.3, -1.2, 0.4), (0.05, 0.0, -0.02)])
def test_a_brake_stops_smoothly_within_its_deceleration(velocity):
    v0 = np.array(velocity)
    start = jnp.asarray(np.stack([np.array([1.0, 2.0, 1.5]), v0, np.array([3.0, -2.0, 1.0])], axis=1))
    dt, deceleration = 0.01, 3.0
    times = np.arange(400) * dt
    p, v, a = np.moveaxis(np.asarray(backups.brake(start, jnp.asarray(times), deceleration)), 1, 0)
    np.testing.assert_allclose(v[:, 0], v0)
    np.testing.assert_allclose(v[:, -100:], 0.0, atol=1e-12)
    np.testing.assert_allclose(a[:, -100:], 0.0, atol=1e-12)
    assert np.all(np.diff(p[:, -100:], axis=1) == 0.0)
    # Slowing down all the way (the start's acceleration is not carried on), within the limit.
    speed = np.linalg.norm(v, axis=0)
    assert np.all(np.diff(speed) <= 1e-12)
    assert np.linalg.norm(a, axis=0).max() <= deceleration * (1 + 1e-9)
    # Position, velocity and acceleration are one motion.
    np.testing.assert_allclose(np.gradient(p, dt, axis=1)[:, 1:-1], v[:, 1:-1], atol=1e-3)
    np.testing.assert_allclose(np.gradient(v, dt, axis=1)[:, 1:-1], a[:, 1:-1], atol=0.1)


def test_a_backup_followed_for_one_step_and_shifted_flies_on_unchanged():
    """The filter's fallback: a drone that follows its backup for a step holds the same motion
    one step later, so it can keep following it for as long as it needs."""
    rng = np.random.default_rng(3)
    settings, data = _setup(grid(4, 0.8, 1.0))
    x0 = jnp.asarray(np.stack([np.array([0.5, -0.3, 1.2]), np.array([0.8, 0.4, -0.1])], axis=1))
    pin = np.stack([np.array([0.52, -0.28, 1.19]), np.array([0.9, 0.3, -0.1]), np.array([0.5, -0.2, 0.0])], axis=1)
    references = backups.references_of_plan(data, settings, _random_plan(data, rng, pin), 8)
    knots = np.asarray(backups.knots_of_references(data, x0, references))
    for _ in range(60):  # past the horizon: the held rest point carries on
        x1 = (jnp.einsum("aij,aj->ai", data.models_A, x0)
              + jnp.einsum("aij,aj->ai", data.models_B, references[:, :2, 0]))
        references = backups.shift(references)
        later = np.asarray(backups.knots_of_references(data, x1, references))
        np.testing.assert_allclose(later[:, :-1], knots[:, 1:], atol=1e-12)
        x0, knots = x1, later
    # At rest, but for the model's slow creep onto the held reference.
    assert np.abs(np.diff(knots, axis=1)).max() < 1e-3


def test_the_backup_of_a_plan_follows_it_then_comes_to_rest():
    rng = np.random.default_rng(4)
    settings, data = _setup(grid(4, 0.8, 1.0))
    pin = np.stack([np.array([0.0, 0.0, 1.0]), np.array([1.2, -0.5, 0.2]), np.zeros(3)], axis=1)
    zeta = _random_plan(data, rng, pin)
    for follow in backups.FOLLOW_CHOICES:
        references = np.asarray(backups.references_of_plan(data, settings, zeta, follow))
        plan = np.einsum("dki,ai->adk", np.asarray(data.ref_rows), np.asarray(zeta))
        np.testing.assert_allclose(references[:, :, :follow + 1], plan[:, :, :follow + 1], atol=1e-12)
        np.testing.assert_allclose(references[:, 1:, -10:], 0.0, atol=1e-12)
        assert not np.allclose(references[:, :, follow + 1], plan[:, :, follow + 1])


def test_the_plan_near_a_backup_meets_its_pinned_values():
    rng = np.random.default_rng(5)
    settings, data = _setup(grid(4, 0.8, 1.0))
    pin = np.stack([np.array([0.3, 0.1, 1.0]), np.array([-0.7, 0.9, 0.0]), np.array([1.0, 0.0, 0.5])], axis=1)
    references = backups.references_of_plan(data, settings, _random_plan(data, rng, pin), 8)
    near = backups.plan_near(data, references)
    at_zero = np.einsum("dz,az->ad", np.asarray(data.ref_rows[:, 0]), np.asarray(near))
    np.testing.assert_allclose(at_zero, np.asarray(references[:, :, 0]), atol=1e-9)
    positions = np.asarray(near) @ np.asarray(data.ref_rows[0]).T
    # A degree-10 polynomial cannot stop dead; it stays within a few centimetres of the stop.
    assert np.abs(positions - np.asarray(references[:, 0])).max() < 0.1


def test_a_plan_is_given_the_first_backup_that_is_clear():
    """A drone parked where the plan's 8-instant backup would come to rest turns that one down; a
    backup that brakes sooner is clear of it. With a drone parked just ahead, none is."""
    settings, data = _setup(grid(4, 0.8, 1.0))
    start, velocity = np.array([0.0, 0.0, 1.0]), np.array([1.5, 0.0, 0.0])
    x0 = jnp.asarray(np.stack([start, velocity], axis=1))
    # The straight line p + v τ: its Bernstein coefficients are evenly spaced along it.
    duration = (settings.horizon - 1) * settings.dt
    zeta = jnp.asarray(start[:, None] + velocity[:, None] * duration * np.linspace(0.0, 1.0, 11)[None, :])

    def parked(where):
        return jnp.broadcast_to(jnp.asarray(where, dtype=float)[:, None], (3, data.rows_pos.shape[0]))[None]

    floor = jnp.asarray([1.0 - settings.tol_collision])
    far = jnp.full((3, data.rows_pos.shape[0]), 100.0)  # where the drone's current backup is: far away
    follow_8 = backups.references_of_plan(data, settings, zeta, 8)
    rest_8 = np.asarray(backups.knots_of_references(data, x0, follow_8))[:, -1]
    found, references, knots, rows = backups.backup_of_plan(data, settings, x0, zeta, parked(rest_8), far, floor)
    assert bool(found)
    assert float(backups.clearance(rows, parked(rest_8), settings)[0]) >= float(floor[0])
    assert np.asarray(knots)[0, -1] < rest_8[0] - 0.2  # it stops short
    found, *_ = backups.backup_of_plan(data, settings, x0, zeta, parked(start + [0.3, 0.0, 0.0]), far, floor)
    assert not bool(found)


def test_a_pair_nearer_than_the_floor_may_stay_as_near_but_come_no_nearer():
    """Two drones hovering 0.2 m apart side by side (scaled 0.70, below 1 − tol, as on close ground
    spots): a backup that holds that distance is clear, one that closes in is not, and without
    the current backup that near (a requirement of 1 − tol) neither is."""
    settings, data = _setup(grid(4, 0.8, 1.0))
    start = np.array([0.0, 0.0, 1.0])
    x0 = jnp.asarray(np.stack([start, np.zeros(3)], axis=1))
    hover = jnp.asarray(np.repeat(start[:, None], 11, axis=1))
    rows_of = lambda where: jnp.broadcast_to(jnp.asarray(where, dtype=float)[:, None],  # noqa: E731
                                             (3, data.rows_pos.shape[0]))
    here, neighbour = rows_of(start), rows_of(start + [0.2, 0.0, 0.0])[None]
    floor = jnp.asarray([1.0 - settings.tol_collision])
    assert float(backups.requirement(here, neighbour, floor, settings)[0]) == pytest.approx(0.2 / settings.theta[0])
    found, *_ = backups.backup_of_plan(data, settings, x0, hover, neighbour, here, floor)
    assert bool(found)
    toward = hover.at[0].set(jnp.linspace(0.0, 0.1, 11))  # drifts 0.1 m toward the neighbour
    found, *_ = backups.backup_of_plan(data, settings, x0, toward, neighbour, here, floor)
    assert not bool(found)
    found, *_ = backups.backup_of_plan(data, settings, x0, hover, neighbour, rows_of([9.0, 9.0, 1.0]), floor)
    assert not bool(found)


def test_every_pair_of_backups_stays_clear_at_every_step():
    """The filter's invariant, step by step, on 8 drones crossing through one point at 0.25 m
    side by side, starved of iterations (most solves fail and fall back): every backup keeps
    every limit and every pair of backups is clear on every row."""
    from swarmgpt.safety.filter import BRAKING, _filter_step_jit, _step_inputs_builder, initial_state

    reference = antipodal_swap(8, 0.7, 1.2, 3.0)
    start = np.asarray(reference.pos[:, 0], float)
    arena = arena_for(np.concatenate([start, reference.waypoint_pos.reshape(-1, 3)]))
    config = SwarmConfig(positions=start, arena=arena, radii=(0.125, 0.125, 0.3)).with_filter(max_iterations=40)
    settings = solver_settings(config)
    data = HorizonData(*(jnp.asarray(a) for a in build_horizon(settings)))
    inputs_at, n_steps = _step_inputs_builder(reference, np.asarray(reference.pos, float), settings)
    state = initial_state(data, start, inputs_at(0).track)
    knots_of = jax.jit(jax.vmap(backups.knots_of_references, in_axes=(None, 0, 0)))
    braked = 0
    for k in range(n_steps):
        state, stats = _filter_step_jit(data, settings, state, inputs_at(k))
        braked += int(np.sum(np.asarray(stats.fallback) == BRAKING))
        knots = knots_of(data, state.x, state.backup)
        rows = np.asarray(knots @ data.rows_pos.T)
        for i in range(8):
            assert bool(backups.keeps_limits(data, settings, knots[i])), (k, i)
            gaps = np.asarray(backups.clearance(jnp.asarray(rows[i]), jnp.asarray(rows), settings))
            assert np.delete(gaps, i).min() >= 1.0 - settings.tol_collision - 1e-9, (k, i)
    assert braked > 0  # the check is exercised: some plans were turned down
