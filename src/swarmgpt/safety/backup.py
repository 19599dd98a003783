"""The backup plan: what a drone flies when no new plan can be shown safe (DESIGN §6).

Every drone holds a backup at every step: a reference sequence, (p_ref, ṗ_ref, p̈_ref) per axis at
the control instants 0 … K − 1, that follows the plan it committed for a few instants
(``FOLLOW_CHOICES``), then brakes to rest (:func:`brake`) and holds there, with the knots the model
predicts for it.
The filter keeps two things true of the backups (:mod:`swarmgpt.safety.filter`):

- every backup keeps the room, speed, acceleration and thrust limits on every constraint row;
- every pair of backups stays clear (Θ′-scaled distance ≥ 1 − tol_collision) on every row, or,
  for a pair that started nearer than that (ground spots), never comes nearer than it was.

A new plan is committed only if a backup of it (follow it, then brake) keeps both against every other
drone's current backup. Otherwise the drone follows the backup it has: that one is still clear,
because every drone that changed its own since checked against it. Following a backup for one
step and shifting it by one instant (:func:`shift`; the last instant holds the rest point) gives
the same motion one step later, so a drone can fall back on it for as many steps as it needs:
unlike a kept plan, whose polynomial extrapolates past the horizon it was made for, a backup
never runs out. The flown motion is each step's first interval of the backups, so the show keeps
every limit and every separation wherever the backups do (up to what the dense interpolation adds
between rows, which the tightened limits cover).

All functions are pure and jit-able, for one drone (vmap over the swarm).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from swarmgpt.safety.problem import HorizonData, SolverSettings
from swarmgpt.safety.solver import limit_violation

#: Instants of the committed plan a backup follows before it brakes, in the order tried: first the
#: longest, which stays closest to the plan that the neighbours planned around, then sooner stops,
#: which give way to a drone stopped ahead. Tried in the order 8, 6, 4, 2, 1, 10, 12, the 144-drone
#: mirror at 0.25 m missed a beat by 0.31 m and 12 drones through one point with 3 neighbour slots
#: missed two (0.27 m); in this order, with 12 first, they and the 169- and 196-drone mirrors are
#: certified. (With 8 alone, 146 of the 64-drone mirror's 4160 plans had no clear backup; 133 of
#: those had one that followed them for 1, 2, 4, 6, 10 or 12 instants.)
FOLLOW_CHOICES = (12, 8, 6, 4, 2, 1)
#: The backup's braking deceleration, as shares of the (tightened) acceleration limit, in the order
#: tried (every follow at the first share, then at the next): the model's lag and the thrust limit
#: need room above it.
BRAKE_SHARES = (0.5, 0.9)
#: Shortest braking time, s: a drone already nearly at rest still settles smoothly.
MIN_BRAKE_TIME_S = 0.5


def brake(start: jax.Array, times: jax.Array, deceleration: float) -> jax.Array:
    """A smooth stop from ``start`` (3, 3) (per axis p, ṗ, p̈): the velocity falls from ṗ to rest
    along the cubic smoothstep, 1 − 3x² + 2x³ of the time x = t / T into the stop, with
    T = max(MIN_BRAKE_TIME_S, 1.5‖ṗ‖ / deceleration), which keeps the deceleration under
    ``deceleration`` (m/s²); the position then holds. The start's p̈ is left out: only p_ref and
    ṗ_ref are inputs (a stop that first carried it on would speed up first).

    Args:
        times: seconds after the start, shape (J,), ≥ 0.

    Returns:
        p, ṗ, p̈ per axis at ``times``, shape (3, 3, J).
    """
    p0, v0 = start[:, 0:1], start[:, 1:2]
    duration = jnp.maximum(MIN_BRAKE_TIME_S, 1.5 * jnp.linalg.norm(v0) / deceleration)
    x = jnp.clip(times / duration, 0.0, 1.0)[None, :]
    position = p0 + duration * v0 * (x**4 / 2 - x**3 + x)
    velocity = v0 * (2 * x**3 - 3 * x**2 + 1)
    acceleration = v0 * (6 * x**2 - 6 * x) / duration
    return jnp.stack([position, velocity, acceleration], axis=1)


def references_of_plan(data: HorizonData, settings: SolverSettings, zeta: jax.Array,
                       follow: jax.Array | int, share: jax.Array | float = BRAKE_SHARES[0]) -> jax.Array:
    """The backup of a plan ``zeta`` (3, 11): its reference at instants 0 … ``follow``, then the
    brake from there at ``share`` of the acceleration limit; shape (3, 3, K) (axis, derivative,
    instant)."""
    plan = jnp.einsum("dki,ai->adk", data.ref_rows, zeta)
    horizon = plan.shape[2]
    instants = jnp.arange(horizon)
    braked = brake(plan[:, :, follow], jnp.maximum(instants - follow, 0) * settings.dt,
                   share * settings.a_max)
    return jnp.where(instants <= follow, plan, braked)


def knots_of_references(data: HorizonData, x0: jax.Array, references: jax.Array) -> jax.Array:
    """Predicted knots 0 … K (3, K+1), m, of a drone at state ``x0`` (3, 2) sent the references
    ``references`` (3, 3, K) (only p_ref and ṗ_ref are inputs)."""
    inputs = jnp.swapaxes(references[:, :2, :], 1, 2).reshape(references.shape[0], -1)  # u_0, u_1, …
    return jnp.einsum("akx,ax->ak", data.P_x0, x0) + jnp.einsum("aku,au->ak", data.P_inputs, inputs)


def shift(references: jax.Array) -> jax.Array:
    """The backup one step later (3, 3, K): instants 1 … K − 1, then the last position at rest."""
    rest = references[:, :, -1:] * jnp.array([1.0, 0.0, 0.0])[None, :, None]
    return jnp.concatenate([references[:, :, 1:], rest], axis=2)


def plan_near(data: HorizonData, references: jax.Array) -> jax.Array:
    """The plan (3, 11) that meets the backup's pinned values (instant 0 of ``references``
    (3, 3, K)) and comes nearest to its reference positions at the instants: the warm start of a
    drone that follows its backup."""
    pinned = jnp.einsum("zp,ap->az", data.pin_inverse, references[:, :, 0])
    eta = (references[:, 0, :] - pinned @ data.ref_rows[0].T) @ data.fit_eta.T
    return pinned + eta @ data.null.T


def clearance(rows: jax.Array, others: jax.Array, settings: SolverSettings) -> jax.Array:
    """Smallest Θ′-scaled distance, over the rows, between positions ``rows`` (3, R) and each of
    ``others`` (N, 3, R), m: shape (N,)."""
    theta = jnp.asarray(settings.theta)[None, :, None]
    return jnp.min(jnp.linalg.norm((others - rows[None]) / theta, axis=1), axis=1)


def requirement(current: jax.Array, others: jax.Array, floor: jax.Array, settings: SolverSettings) -> jax.Array:
    """The scaled distance (N,) a drone's new backup must keep from each of ``others`` (N, 3, R):
    ``floor`` (N,), or, from a drone its current backup ``current`` (3, R) comes nearer to, no
    nearer than that."""
    return jnp.minimum(floor, clearance(current, others, settings))


def keeps_limits(data: HorizonData, settings: SolverSettings, knots: jax.Array) -> jax.Array:
    """Whether the knots (3, K+1) keep every own limit on every constraint row."""
    return jnp.all(limit_violation(knots, (data.rows_pos, data.rows_vel, data.rows_acc), settings) <= 1.0)


def backup_of_plan(data: HorizonData, settings: SolverSettings, x0: jax.Array, zeta: jax.Array,
                   others: jax.Array, current: jax.Array,
                   floor: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The first backup of the plan ``zeta`` (3, 11) (follow it for each of ``FOLLOW_CHOICES`` in
    turn, then brake) that keeps every limit and keeps the :func:`requirement` from each of the
    other backups' rows ``others`` (N, 3, R), m, for a drone at ``x0`` (3, 2) whose current backup
    has the rows ``current`` (3, R). The requirement is worked out only for a backup that comes
    nearer than ``floor`` (N,) to some drone: most are clear of every drone by more.

    Returns:
        found (bool), and the backup's references (3, 3, K), knots (3, K+1) and rows (3, R) (the
        last one tried where none was found).
    """
    follows = jnp.asarray(FOLLOW_CHOICES * len(BRAKE_SHARES))
    shares = jnp.repeat(jnp.asarray(BRAKE_SHARES), len(FOLLOW_CHOICES))

    def candidate(i):
        references = references_of_plan(data, settings, zeta, follows[i], shares[i])
        knots = knots_of_references(data, x0, references)
        rows = knots @ data.rows_pos.T
        gaps = clearance(rows, others, settings)
        clear = jax.lax.cond(jnp.all(gaps >= floor), lambda: jnp.asarray(True),
                             lambda: jnp.all(gaps >= requirement(current, others, floor, settings)))
        found = clear & keeps_limits(data, settings, knots)
        return found, references, knots, rows

    def next_choice(carry):
        return (carry[0] + 1, *candidate(carry[0]))

    _, found, references, knots, rows = jax.lax.while_loop(
        lambda carry: ~carry[1] & (carry[0] < follows.shape[0]), next_choice, (jnp.asarray(1), *candidate(0)))
    return found, references, knots, rows
