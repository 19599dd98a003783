"""The distributed receding-horizon safety filter: Reference in, Trajectories out.

Before the first step, where the reference lets drones touch each other's envelope between beats,
their crossing is planned for the whole swarm at once (:mod:`swarmgpt.safety.spread`, ``[filter]
spread_crossings``): the drones then track references that keep them apart instead of meeting
head-on, and the steps below make what is flown safe, as for any reference.

At each control step k every drone solves its horizon problem (:mod:`swarmgpt.safety.solver`)
against its neighbours' latest predictions. Drones are visited in order inside one step
(Gauss–Seidel): drone r sees the fresh plans of drones < r and the shifted plans of drones > r, so
every constrained pair was checked against the other drone's current plan by the later drone.
A drone constrains at most ``max_neighbours``. Every plan is also checked, on the rows it
commits, against the drones near there (up to ``CHECKED_NEIGHBOURS`` × ``max_neighbours`` of
them), and where it comes too near one it did not constrain (in a crowd with more near drones
than slots, or past a crowded neighbour stuck on its previous plan) the drone is solved once more
with those drones in its first slots (the plan kept is the one clearer of them), so no pair goes
unchecked where it is about to be flown.
Only the first reference of each plan is sent; it was fixed by the continuity constraint one
step earlier, so the flown state x_{k+1} = A x_k + B u_k never depends on a solve that has not
happened yet.

A solve that does not converge is retried with fallbacks (1 waypoint equalities softened into the
cost, 2 the reference slowed to half speed, 3 hold position); the best attempt is kept and
flagged. A solve as asked (level 0) whose enforced waypoints are provably out of reach from the
drone's state under the speed limit (:func:`swarmgpt.safety.solver.waypoints_out_of_reach`) can
only spend its iterations failing: it is cut short after ``SEED_ITERATIONS``, enough to seed
level 1 (starting level 1 from the previous plan instead cost beats: on the 200-drone spin the
mean beat miss grew from 0.21 m to 0.25 m). Every fallback iterates from the best plan of the
attempt before it (which has already worked its way around the neighbours: it converges in far
fewer iterations than from the old plan), with the penalty already high
(``FALLBACK_RHO_START``: from the usual ρ = 1 it would first undo that progress), stops once it
has stalled (``SolverSettings.stall_iterations``: in a crowd, fallbacks that could not get clear
ran their whole budget, half of all iterations on the 144-drone mirror), and returns
its best iterate, counting from the drone's previous plan, so a fallback (which has no waypoint
equalities) returns the previous plan, which every neighbour planned around, whenever that
still meets every flight constraint and nothing better was found.
Among the attempts, none is chosen that breaks a limit on its committed rows (the first
intervals, which the next solves can no longer change) when the previous plan keeps them: the
drone then keeps its previous plan (level 4), late rather than unsafe; at the next step its
attempts get ``STUCK_ITERATIONS`` each (a drone stuck in a crowd stays stuck for steps, and spent
every attempt's whole budget each time), and a drone whose solve as asked failed with no neighbour
to constrain (its own limits kept it from its beats, not provably) gets ``UNREACHED_ITERATIONS``
for the next one.

What guarantees safety is the backup (:mod:`swarmgpt.safety.backup`): every drone holds one, its
committed plan followed for a few instants and then a stop, and every pair of backups is clear and
every backup keeps every limit over the whole horizon. The chosen plan is committed only if a
backup of it keeps that true against every other drone's current backup. Otherwise the drone
solves once more with the drones whose backups it came too near of in its first slots, their
backups as their predictions; then tries its previous plan on the same terms; and when nothing
passes, it follows its backup (level 5, ``BRAKING``), which is still clear: every drone that
changed its own since checked against it. So however the solves went, no step commits a motion
that breaks a limit or comes too near another drone on a constraint row (the tightened limits
cover the motion between rows). The certificate
(:func:`swarmgpt.safety.certify`) decides whether the result is safe.

The state of the filter is data (:class:`FilterState`), a step is a pure jitted function of it,
and :func:`filter_reference` is the thin shell that loops and reports progress.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ConfigError
from swarmgpt.motion.types import Reference
from swarmgpt.safety import backup as backups
from swarmgpt.safety.flown import dense_from_knots, interpolation_weights
from swarmgpt.safety.problem import HorizonData, SolverSettings, build_horizon, solver_settings
from swarmgpt.safety.solver import (DroneProblem, SolveResult, knots_of_plan, plan_violation, solve,
                                    waypoints_out_of_reach)
from swarmgpt.safety.spread import spread_crossings
from swarmgpt.safety.types import SafetyInputError, Trajectories

#: Dense output: at least this rate, and a whole number of samples per control step.
MIN_DENSE_RATE_HZ = 100.0
FALLBACK_HOLD = 3
#: No attempt kept every limit on its committed rows: the drone keeps its previous plan.
KEPT_PREVIOUS = 4
#: The committed plan's backup (follow it, then brake) could not be shown to keep every limit and
#: stay clear of every other drone's backup: the drone follows its current backup
#: (:mod:`swarmgpt.safety.backup`).
BRAKING = 5
#: Level 0 as the fallback loops' start. Strongly typed: from a weakly typed 0 every level, and the
#: ``kept`` flag of the state, came out weakly typed, and the jitted step compiled the whole step a
#: second time at its second call (6 s at 200 drones).
_NO_LEVEL = np.zeros((), dtype=int)
#: Iterations of a solve as asked whose beats are out of reach (it only seeds level 1). On the
#: 200-drone spin (with FALLBACK_RHO_START): 1 / 5 / 10 / 20 / 50 iterations gave 35.9 / 30.9 /
#: 33.4 / 36.1 / 41.6 iterations per solve and mean beat misses of 0.181 / 0.087 / 0.088 / 0.096 /
#: 0.104 m.
SEED_ITERATIONS = 10
#: The penalty ρ a fallback starts from. A fallback iterates from the attempt before it, already
#: near every limit: from ``rho_start`` (1) it first spends some 50 iterations ramping ρ up again,
#: loosening what that attempt had tightened. On the 200-drone spin (50 seed iterations), fallbacks
#: from ρ = 1 / 1e3 / 1e4 gave 52.4 / 41.6 / 40.8 iterations per solve (271 / 216 / 211 per
#: level-1 solve) and mean beat misses of 0.184 / 0.104 / 0.106 m. A solve as asked, from the
#: shifted previous plan, is faster from ρ = 1 (from 1e4 it took 30.1 iterations, not 9.4).
FALLBACK_RHO_START = 1e3
#: Share of the soft-waypoint weight at fallback 2: a pull weak enough to give way to neighbours
#: where the full pull (fallback 1) finds no feasible plan, strong enough to keep approaching.
SLOW_WAYPOINT_PULL = 0.1
#: Iterations per attempt for a drone that kept its previous plan at the last step. Such a drone
#: is stuck in a crowd for steps on end, every attempt running out of iterations; when it gets
#: free, its first attempt converged in 54–69 iterations (the 64-drone mirror, the 8-drone
#: crossing), and a fallback from there in about 25. 60 / 150 / 600: 64.1 / 66.1 / 76.5 iterations
#: per solve on the 8-drone crossing, 57.3 / 58.2 / 62.7 on the 64-drone mirror, beats and
#: certificates unchanged.
STUCK_ITERATIONS = 60
#: Iterations of the solve as asked for a drone whose solve as asked failed at the last step with
#: no neighbour to constrain: its own limits kept it from its beats, which the reach bound (sound,
#: not sharp) did not prove, and the same beats, one step nearer, are as far out of reach. On the
#: 200-drone spin at the small envelope such solves ran their 600 iterations 647 times, 75 % of
#: all iterations; with 60: 17.8 iterations per solve, not 39.6, mean beat miss 0.076 m as before.
#: (Drones deflected by neighbours are left out: with them, the 12-drone crossing missed a beat.)
UNREACHED_ITERATIONS = 60
#: Solves per drone and step: one with the neighbours :func:`select_neighbours` chose and, only
#: where that plan comes within the envelope of a drone it did not constrain on the rows it
#: commits, one more with those drones in its slots. (Checking crowded drones only let the
#: 16-drone crossing through one point collide: a drone passed a crowded one stuck on its plan.)
MAX_SOLVES = 2
#: The plan is checked against the drones whose committed rows came within ``neighbour_factor``
#: of its own at the start of the step, at most this many times ``max_neighbours`` of them.
CHECKED_NEIGHBOURS = 3

Progress = Callable[[int, int], None]


class FilterState(NamedTuple):
    """What carries from one control step to the next (N drones, K horizon).

    x: flown state per axis [p, v], shape (N, 3, 2). pin: p_ref, ṗ_ref, p̈_ref the next plan must
    start with, (N, 3, 3). warm: shifted previous plan's coefficients, (N, 3, 11). plans: every
    drone's predicted knots for this step, (N, 3, K+1), m. kept: the drone kept its previous
    plan at the last step (no attempt kept the limits), (N,), bool. unreached: its solve as
    asked failed at the last step with no neighbour to constrain (its own limits ruled the beats
    out), (N,), bool. backup: every drone's backup, p_ref, ṗ_ref, p̈_ref per axis at instants
    0 … K − 1, (N, 3, 3, K) (:mod:`swarmgpt.safety.backup`).
    """

    x: jax.Array
    pin: jax.Array
    warm: jax.Array
    plans: jax.Array
    kept: jax.Array
    unreached: jax.Array
    backup: jax.Array


class StepInputs(NamedTuple):
    """Per-step data prepared outside the jitted step.

    track: reference at knots 1 … K, (N, 3, K). slow: the reference at half speed, (N, 3, K).
    wp_rows: (W, K+1). wp_target: (N, 3, W). wp_mask: (N, W).
    """

    track: jax.Array
    slow: jax.Array
    wp_rows: jax.Array
    wp_target: jax.Array
    wp_mask: jax.Array


class StepStats(NamedTuple):
    """Per-drone results of one step: applied reference u_k (N, 3, 2); next flown position
    (N, 3); iterations, converged, score, fallback, crowded (see :func:`select_neighbours`), each
    (N,); residuals per family relative to tolerance (N, 6) (order of solver.SolveResult.residuals)."""

    applied: jax.Array
    position: jax.Array
    iterations: jax.Array
    converged: jax.Array
    score: jax.Array
    fallback: jax.Array
    crowded: jax.Array
    residuals: jax.Array


def initial_state(data: HorizonData, positions: np.ndarray, first_track: np.ndarray) -> FilterState:
    """Hovering at ``positions`` (N, 3): zero velocity, a reference that holds position.

    Until the first solve, each drone's prediction is its own reference (``first_track``, the
    reference at knots 1 … K, shape (N, 3, K)): a neighbour's intent is a far better guess than
    "it stays where it is", which would put it in the path of everyone dancing past its start.
    """
    n = positions.shape[0]
    x = np.zeros((n, 3, 2))
    x[:, :, 0] = positions
    pin = np.zeros((n, 3, 3))
    pin[:, :, 0] = positions
    # A constant polynomial has every Bernstein coefficient equal to the constant.
    warm = np.repeat(positions[:, :, None], 11, axis=2)
    plans = np.concatenate([positions[:, :, None], first_track], axis=2)
    # The first backups hover where the drones stand.
    backup = np.zeros((n, 3, 3, data.ref_rows.shape[1]))
    backup[:, :, 0] = positions[:, :, None]
    return FilterState(*(jnp.asarray(a) for a in (x, pin, warm, plans, np.zeros(n, dtype=bool),
                                                   np.zeros(n, dtype=bool), backup)))


def closest_approach(paths: jax.Array, settings: SolverSettings) -> jax.Array:
    """Smallest Θ′-scaled distance² between every pair of drones at the same sample of ``paths``
    (N, 3, J), m: shape (N, N), inf on the diagonal."""
    n = paths.shape[0]

    def closer(best, sample):
        return jnp.minimum(best, jnp.sum((sample[:, None, :] - sample[None, :, :]) ** 2, axis=-1)), None

    samples = jnp.moveaxis(paths, 2, 0) / jnp.asarray(settings.theta)  # (J, N, 3)
    best, _ = jax.lax.scan(closer, jnp.full((n, n), jnp.inf), samples)
    return jnp.where(jnp.eye(n, dtype=bool), jnp.inf, best)


def select_neighbours(plans: jax.Array, track: jax.Array,
                      settings: SolverSettings) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The drones within ``neighbour_factor`` (Θ′-scaled) that each drone constrains, at most
    ``max_neighbours``: first the near drones that solve before it in the step (nearest first),
    then the near ones after it.

    Two drones are near when their predictions or their references come close anywhere in the
    horizon: predictions alone miss the first step, when every plan still says "hover".

    A pair is safe when the later drone of the two (Gauss–Seidel order) constrains the earlier
    one, whose fresh plan it sees; the earlier drone only sees the later one's previous plan. So
    each drone spends its slots on the drones before it first: every pair is checked unless more
    than ``max_neighbours`` near drones come before one drone (``crowded`` then says so;
    :func:`filter_step` then checks each plan, where it commits, against the near drones left
    out).

    Args:
        plans: predicted knots 0 … K, shape (N, 3, K+1), m.
        track: reference at knots 1 … K, shape (N, 3, K), m.

    Returns:
        index (N, M) and mask (N, M) with M = min(max_neighbours, N − 1) (at least 1), and
        crowded (N,): more drones before it were near than there are slots, so a pair may have
        gone unchecked.
    """
    n = plans.shape[0]

    # Predictions rank the neighbours (where each drone now means to fly); a reference that
    # comes close marks a drone near too, but many references may cross one point at once.
    planned = closest_approach(plans, settings)
    min_d2 = jnp.minimum(planned, closest_approach(track, settings))
    m = max(1, min(settings.max_neighbours, n - 1))
    near2 = settings.neighbour_factor**2
    near = min_d2 < near2
    before = jnp.arange(n)[None, :] < jnp.arange(n)[:, None]  # [r, j]: j solves before r
    # Near drones before r rank first (by distance), then near ones after r, then the rest.
    rank = jnp.where(near, jnp.minimum(planned, near2) + jnp.where(before, 0.0, 2 * near2), jnp.inf)
    index = smallest(rank, m)
    mask = jnp.take_along_axis(near, index, axis=1)
    return index, mask, jnp.sum(near & before, axis=1) > m


def _attempt(data: HorizonData, settings: SolverSettings, problem: DroneProblem, slow, level,
             start=None, iterations=None) -> SolveResult:
    """Solve at a fallback level: 0 as asked, 1 waypoint equalities softened into the cost,
    2 the reference at half speed with a gentler pull to the waypoints, 3 hold the current
    position (no waypoints).

    Level 2 keeps pulling towards the waypoints: a drone late for its beat that merely slowed
    down would fall further behind with every step it spends there."""
    hold = jnp.repeat(problem.x0[:, :1], settings.horizon, axis=1)
    track = jnp.where(level == 2, slow, jnp.where(level == FALLBACK_HOLD, hold, problem.track))
    pull = jnp.where(level == 1, 1.0, jnp.where(level == 2, SLOW_WAYPOINT_PULL, 0.0))
    fallback_rho = float(np.clip(FALLBACK_RHO_START, settings.rho_start, settings.rho_max))
    rho = jnp.where(level == 0, settings.rho_start, fallback_rho)
    return solve(data, problem._replace(wp_mask=problem.wp_mask & (level == 0),
                                        wp_soft=problem.wp_mask * pull, track=track), settings, start,
                 iterations, rho, jnp.where(level == 0, settings.max_iterations, settings.stall_iterations))


def _solve_with_fallbacks(data, settings, problem: DroneProblem, slow, stuck=False, unreached=False):
    """Returns the plan to propose (the backup check in :func:`filter_step` decides whether it is
    flown), its fallback level, the iterations spent on all attempts and
    whether the solve as asked failed with no neighbour to constrain (``unreached`` at the next
    step).

    A drone ``stuck`` (it kept its previous plan at the last step) gets ``STUCK_ITERATIONS``
    per attempt, not ``settings.max_iterations``; a drone whose beats were ``unreached`` at the
    last step gets ``UNREACHED_ITERATIONS`` for its solve as asked.

    The plan is the first converged attempt that keeps every limit on its committed rows
    (:func:`swarmgpt.safety.solver.plan_violation`), else the best-scoring attempt that does.
    When no attempt does, the drone keeps its previous plan (level ``KEPT_PREVIOUS``) if that
    still does: every neighbour that solved before it in this step planned around that plan, and
    keeping it can make the drone late. When neither keeps the limits, the less violating of the
    two is returned (its residuals say by how much)."""
    def keeps_limits(result: SolveResult):
        return jnp.all(plan_violation(data, problem, settings, result.zeta)[1:] <= 1.0)

    # A level 0 that provably cannot converge still seeds level 1 (its best iterate, which has
    # worked its way towards the beats within the limits, is a better start for the pull
    # than the previous plan), but it is cut short: the seed is good long before it would fail.
    reachable = ~jnp.any(waypoints_out_of_reach(data, problem, settings))
    budget = jnp.where(stuck, min(STUCK_ITERATIONS, settings.max_iterations), settings.max_iterations)
    as_asked = jnp.where(unreached, jnp.minimum(budget, UNREACHED_ITERATIONS), budget)
    first = _attempt(data, settings, problem, slow, 0,
                     iterations=jnp.where(reachable, as_asked, min(SEED_ITERATIONS, settings.max_iterations)))
    first_ok = keeps_limits(first)

    def not_done(carry):
        best, ok, level, _, _ = carry
        return ~(best.converged & ok) & (level < FALLBACK_HOLD)

    def next_level(carry):
        best, ok, level, used, spent = carry
        level = level + 1
        trial = _attempt(data, settings, problem, slow, level, best.zeta, budget)
        trial_ok = keeps_limits(trial)
        take = jnp.where(trial_ok == ok, trial.converged | (trial.score < best.score), trial_ok)
        best = jax.tree_util.tree_map(lambda a, b: jnp.where(take, a, b), trial, best)
        return best, ok | trial_ok, level, jnp.where(take, level, used), spent + trial.iterations

    best, ok, _, used, spent = jax.lax.while_loop(
        not_done, next_level, (first, first_ok, _NO_LEVEL, _NO_LEVEL, first.iterations))

    def previous_if_better(best: SolveResult):
        kept = plan_violation(data, problem, settings, problem.warm)
        best_gap = jnp.max(plan_violation(data, problem, settings, best.zeta)[1:])
        keep = jnp.max(kept[1:]) < best_gap
        everywhere = plan_violation(data, problem, settings, problem.warm, committed_only=False)
        previous = SolveResult(
            zeta=problem.warm, knots=knots_of_plan(data, problem, problem.warm), iterations=best.iterations,
            converged=jnp.asarray(False), score=jnp.max(everywhere), residuals=everywhere)
        return jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), previous, best), keep

    result, keep = jax.lax.cond(ok, lambda best: (best, jnp.asarray(False)), previous_if_better, best)
    alone = ~jnp.any(problem.nb_mask)
    return result, jnp.where(keep, KEPT_PREVIOUS, used), spent, ~first.converged & alone


class _Proposal(NamedTuple):
    """A plan put to the backup check: the solve, its fallback level, the iterations spent so far,
    whether a backup of it was found clear, and that backup's references (3, 3, K) and rows (3, R)."""

    result: SolveResult
    level: jax.Array
    spent: jax.Array
    found: jax.Array
    references: jax.Array
    rows: jax.Array


def _empty_result(data: HorizonData) -> SolveResult:
    """A SolveResult of the right shapes, to start a loop that keeps the best of its solves."""
    knots = data.P_eta.shape[1]
    return SolveResult(zeta=jnp.zeros((3, data.null.shape[0])), knots=jnp.zeros((3, knots)),
                       iterations=jnp.asarray(0), converged=jnp.asarray(False), score=jnp.asarray(jnp.inf),
                       residuals=jnp.zeros(6))


def committed_candidates(committed: jax.Array, count: int, settings: SolverSettings) -> tuple[jax.Array, jax.Array]:
    """For every drone, the drones whose committed rows come within ``neighbour_factor`` of its
    own (Θ′-scaled, at the same row): at most ``count`` of them, in index order.

    Args:
        committed: every drone's positions on the committed rows, shape (N, 3, Rc), m.

    Returns:
        index (N, count) and valid (N, count) (the real entries).
    """
    near = closest_approach(committed, settings) < settings.neighbour_factor**2
    index = jax.vmap(lambda row: jnp.nonzero(row, size=count, fill_value=0)[0])(near)
    return index, jnp.arange(count)[None, :] < jnp.sum(near, axis=1)[:, None]


def smallest(values: jax.Array, k: int) -> jax.Array:
    """Indices of the ``k`` smallest entries of each row of ``values`` (N, J), smallest first,
    ties by index: ``lax.top_k(-values, k)[1]`` as k passes of argmin, which on a CPU is 5× faster
    for k ≪ J (200 × 200, k = 10: 0.9 ms, not 4.6). Non-finite entries come last."""
    rows = jnp.arange(values.shape[0])
    # Picked entries become inf, above every unpicked one (non-finite ones become the largest
    # finite number), so no index is picked twice.
    start = jnp.where(jnp.isfinite(values), values, jnp.finfo(values.dtype).max)

    def pick(remaining, _):
        column = jnp.argmin(remaining, axis=1)
        return remaining.at[rows, column].set(jnp.inf), column

    return jax.lax.scan(pick, start, None, length=k)[1].T


def slots_with(conflicts: jax.Array, slots: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """New neighbour slots for a drone: the checked drones in ``conflicts`` (C,) (the scaled
    distance where one came too near unconstrained, inf elsewhere) first, nearest first, then
    the constrained neighbours of ``slots``/``mask`` (M,), in their order. Slots are positions in
    the drone's pool: its M neighbours, then its C checked drones.

    Returns:
        slots (M,) and mask (M,).
    """
    m = slots.shape[0]
    # Conflicts are scaled distances below 1: shifted below every slot position.
    key = jnp.concatenate([conflicts - 2.0, jnp.where(mask, jnp.arange(m, dtype=float), jnp.inf)])
    chosen = smallest(key[None], m)[0]
    return jnp.concatenate([m + jnp.arange(conflicts.shape[0]), slots])[chosen], jnp.isfinite(key[chosen])


def filter_step(data: HorizonData, settings: SolverSettings, state: FilterState,
                inputs: StepInputs) -> tuple[FilterState, StepStats]:
    """One control step for the whole swarm (pure; jit with ``settings`` static)."""
    index, mask, crowded = select_neighbours(state.plans, inputs.track, settings)
    n, m = state.x.shape[0], index.shape[1]
    theta = jnp.asarray(settings.theta)[None, :, None]
    too_near = 1.0 - settings.tol_collision
    count = min(n - 1, CHECKED_NEIGHBOURS * m)
    checked, checked_valid = committed_candidates(jnp.einsum("nak,ck->nac", state.plans, data.committed_pos),
                                                  count, settings)

    knots_before = jax.vmap(backups.knots_of_references, in_axes=(None, 0, 0))(data, state.x, state.backup)
    rows_before = knots_before @ data.rows_pos.T

    def one_drone(carry, r):
        plans, backup, backup_rows = carry
        candidates, valid = checked[r], checked_valid[r]
        # Everything the solves need, gathered once: a loop that read the swarm's arrays would
        # copy them at every drone.
        pool = jnp.concatenate([index[r], candidates])  # neighbour slots index this
        pool_knots = plans[pool]
        asked = DroneProblem(
            x0=state.x[r], pin=state.pin[r], track=inputs.track[r], wp_rows=inputs.wp_rows,
            wp_target=inputs.wp_target[r], wp_mask=inputs.wp_mask[r],
            wp_soft=jnp.zeros_like(inputs.wp_mask[r]), nb_knots=pool_knots[:m], nb_mask=mask[r],
            warm=state.warm[r])
        slow, kept, unreached_before = inputs.slow[r], state.kept[r], state.unreached[r]

        near = pool_knots[m:] @ data.committed_pos.T  # the checked drones' committed rows

        def conflicts_of(knots, slots, slot_mask):
            """Scaled distance to each checked drone that comes too near unconstrained, (C,), inf
            elsewhere, and the smallest to any checked drone."""
            own = knots @ data.committed_pos.T
            clearance = jnp.min(jnp.linalg.norm((near - own[None]) / theta, axis=1), axis=1)
            clearance = jnp.where(valid, clearance, jnp.inf)
            constrained = jnp.any((candidates[:, None] == pool[slots][None, :]) & slot_mask[None, :], axis=1)
            return jnp.where((clearance < too_near) & ~constrained, clearance, jnp.inf), jnp.min(clearance)

        def solve_once(loop):
            tries, slots, slot_mask, _, best, best_clearance, spent = loop
            problem = asked._replace(nb_knots=pool_knots[slots], nb_mask=slot_mask)
            result, level, used, unreached = _solve_with_fallbacks(data, settings, problem, slow, kept,
                                                                   unreached_before)
            # Every drone is checked, crowded or not: one whose crowded neighbour is stuck on its
            # previous plan (keeping it, not avoiding anyone) must keep clear of it.
            conflicts, clearance = conflicts_of(result.knots, slots, slot_mask)
            # The retry may give up a slot its first solve needed: the plan kept is the one
            # that keeps clear of the drones checked by the larger margin.
            better = (tries == 0) | (clearance > best_clearance)
            best = jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), (result, level, unreached), best)
            slots, slot_mask = jax.lax.cond(jnp.any(jnp.isfinite(conflicts)), slots_with,
                                            lambda conflicts, slots, slot_mask: (slots, slot_mask),
                                            conflicts, slots, slot_mask)
            return (tries + 1, slots, slot_mask, conflicts, best, jnp.where(better, clearance, best_clearance),
                    spent + used)

        def unsettled(loop):
            tries, conflicts = loop[0], loop[3]
            return (tries == 0) | ((tries < MAX_SOLVES) & jnp.any(jnp.isfinite(conflicts)))

        placeholder = (_empty_result(data), _NO_LEVEL, jnp.asarray(False))
        start = (jnp.asarray(0), jnp.arange(m), mask[r], jnp.full(candidates.shape, jnp.inf), placeholder,
                 jnp.asarray(-jnp.inf), jnp.asarray(0))
        _, slots, slot_mask, _, (result, level, unreached), _, spent = jax.lax.while_loop(unsettled, solve_once, start)

        # The plan is committed only if a backup of it keeps every limit and stays clear of every
        # other drone's backup (a pair nearer than that from the start never comes nearer). Else
        # the drone solves once more around the backups it came too near of; else it keeps its
        # previous plan, on the same terms; else it follows its backup.
        floor = jnp.where(jnp.arange(n) != r, too_near, -jnp.inf)

        def gated(result, level, spent):
            found, references, _, rows = backups.backup_of_plan(data, settings, state.x[r], result.zeta,
                                                                backup_rows, rows_before[r], floor)
            return _Proposal(result, level, spent, found, references, rows)

        def around_backups(result, level, spent, *_):
            """The plan solved again with the drones whose backups its own came too near of in its
            first slots, their backups as their predictions."""
            first = backups.references_of_plan(data, settings, result.zeta, backups.FOLLOW_CHOICES[0])
            gap = backups.clearance(backups.knots_of_references(data, state.x[r], first) @ data.rows_pos.T,
                                    backup_rows, settings) - backups.requirement(rows_before[r], backup_rows, floor,
                                                                                  settings)
            nearest = smallest(jnp.where(gap < 0, gap, jnp.inf)[None], m)[0]
            nearest_knots = jax.vmap(backups.knots_of_references, in_axes=(None, 0, 0))(
                data, state.x[nearest], backup[nearest])
            key = jnp.concatenate([jnp.where(gap[nearest] < 0, jnp.arange(m, dtype=float), jnp.inf),
                                   jnp.where(slot_mask, m + jnp.arange(m, dtype=float), jnp.inf)])
            chosen = smallest(key[None], m)[0]
            problem = asked._replace(nb_knots=jnp.concatenate([nearest_knots, pool_knots[slots]])[chosen],
                                     nb_mask=jnp.isfinite(key[chosen]))
            again, again_level, used, _ = _solve_with_fallbacks(data, settings, problem, slow, kept, unreached_before)
            return gated(again, again_level, spent + used)

        def previous_plan(result, level, spent, *_):
            previous = result._replace(zeta=state.warm[r], knots=knots_of_plan(data, asked, state.warm[r]),
                                       converged=jnp.asarray(False))
            return gated(previous, jnp.asarray(KEPT_PREVIOUS, dtype=level.dtype), spent)

        proposal = gated(result, level, spent)
        proposal = jax.lax.cond(proposal.found, lambda *a: _Proposal(*a), around_backups, *proposal)
        # Only a drone whose own attempts all broke a limit is stuck (STUCK_ITERATIONS): a plan
        # turned down for its backup may well have converged.
        stuck = proposal.level == KEPT_PREVIOUS
        proposal = jax.lax.cond(proposal.found, lambda *a: _Proposal(*a), previous_plan, *proposal)
        result, level, spent, commit, references, rows = proposal
        followed = backups.shift(state.backup[r])
        pin_next = jnp.where(commit, jnp.einsum("dz,az->ad", data.pin_next, result.zeta), followed[:, :, 0])
        warm_next = jnp.where(commit, jnp.einsum("zy,ay->az", data.shift, result.zeta),
                              backups.plan_near(data, followed))
        # A drone's own backup is unchanged until its turn: read from before the scan, so that the
        # carried arrays are only read by the checks and written in place (a read beside the
        # write made XLA copy them at every drone).
        carry = (plans.at[r].set(jnp.where(commit, result.knots, knots_before[r])),
                 backup.at[r].set(jnp.where(commit, references, state.backup[r])),
                 backup_rows.at[r].set(jnp.where(commit, rows, rows_before[r])))
        return carry, (pin_next, warm_next,
                       result.converged & commit, result.score, jnp.where(commit, level, BRAKING), stuck, spent,
                       result.residuals, unreached)

    (plans, backup, _), per_drone = jax.lax.scan(
        one_drone, (state.plans, state.backup, rows_before), jnp.arange(n))
    pin_next, warm_next, converged, score, level, stuck, spent, residuals, unreached = per_drone

    applied = state.pin[:, :, :2]  # u_k = [p_ref, ṗ_ref] fixed one step ago
    x_next = (jnp.einsum("aij,naj->nai", data.models_A, state.x)
              + jnp.einsum("aij,naj->nai", data.models_B, applied))
    shifted = jnp.concatenate([plans[:, :, 1:], plans[:, :, -1:]], axis=2)
    next_state = FilterState(
        x=x_next,
        pin=pin_next,
        warm=warm_next,
        plans=shifted,
        kept=stuck,
        unreached=unreached,
        backup=jax.vmap(backups.shift)(backup))
    stats = StepStats(applied=applied, position=x_next[:, :, 0], iterations=spent,
                      converged=converged, score=score, fallback=level, crowded=crowded, residuals=residuals)
    return next_state, stats


_filter_step_jit = jax.jit(filter_step, static_argnums=(1,))


def _check_inputs(reference: Reference, config: SwarmConfig) -> None:
    n = config.n_drones
    if reference.pos.ndim != 3 or reference.pos.shape[0] != n or reference.pos.shape[2] != 3:
        raise SafetyInputError(
            f"reference: positions have shape {reference.pos.shape}, expected ({n}, T, 3) for "
            f"the {n} drones of the configuration")
    if reference.t.shape[0] != reference.pos.shape[1] or reference.t.shape[0] < 2:
        raise SafetyInputError(
            f"reference: {reference.t.shape[0]} sample times for {reference.pos.shape[1]} positions "
            "(need the same number, at least 2)")
    if not np.all(np.isfinite(reference.pos)):
        bad = np.argwhere(~np.isfinite(reference.pos))[0]
        raise SafetyInputError(f"reference: drone {bad[0]} has a non-finite position at sample {bad[1]}")
    W = reference.waypoint_times.shape[0]
    if reference.waypoint_pos.shape != (n, W, 3) or reference.waypoint_mask.shape != (n, W):
        raise SafetyInputError(
            f"reference: waypoint arrays have shapes {reference.waypoint_pos.shape} and "
            f"{reference.waypoint_mask.shape}, expected ({n}, {W}, 3) and ({n}, {W})")
    if not np.all(np.isfinite(reference.waypoint_pos[reference.waypoint_mask])):
        raise SafetyInputError("reference: an enforced waypoint is not a finite position")
    pos = np.asarray(reference.pos[:, 0], dtype=float)
    outside = np.where(np.any((pos < config.arena.lo) | (pos > config.arena.hi), axis=1))[0]
    if outside.size:
        i = int(outside[0])
        raise ConfigError(
            f"config: drone {i} starts at {pos[i].round(3).tolist()}, outside the arena "
            f"{list(config.arena.min)}..{list(config.arena.max)}; the filter cannot make it safe")


def _control_rate_reference(reference: Reference, rate_hz: float) -> np.ndarray:
    """Reference positions at the control rate from ``reference.t[0]``, shape (N, S, 3),
    S = duration·rate + 1."""
    n_steps = int(round(reference.duration * rate_hz)) + 1
    if abs(reference.rate_hz - rate_hz) < 1e-9 and n_steps == reference.pos.shape[1]:
        return np.asarray(reference.pos, dtype=float)
    times = float(reference.t[0]) + np.arange(n_steps) / rate_hz
    out = np.empty((reference.n_drones, n_steps, 3))
    for n in range(reference.n_drones):
        for a in range(3):
            out[n, :, a] = np.interp(times, reference.t, reference.pos[n, :, a])
    return out


def _spread(reference: Reference, ref_pos: np.ndarray, config: SwarmConfig, settings: SolverSettings):
    """The crowded crossings of ``ref_pos`` (N, S, 3) spread out, on the solver's own terms (its
    inflated envelope Θ′, speed limit and room), and only while airborne (a ground-to-ground
    show's take-off and landing stay as the motion stage planned them)."""
    start = float(reference.t[0])
    window = None
    if reference.phases is not None:
        window = (float(reference.phases[1]) - start, float(reference.phases[2]) - start)
    return spread_crossings(ref_pos, settings.dt, np.asarray(reference.waypoint_times, dtype=float) - start,
                            np.asarray(reference.waypoint_mask, dtype=bool), np.asarray(settings.theta),
                            settings.v_max, np.asarray(settings.box_lo), np.asarray(settings.box_hi), window)


def _step_inputs_builder(reference: Reference, ref_pos: np.ndarray, settings: SolverSettings):
    """A function k ↦ StepInputs for control step k."""
    K, dt = settings.horizon, settings.dt
    n_steps = ref_pos.shape[1]
    # Hold the last reference sample beyond the end of the show.
    padded = np.concatenate([ref_pos, np.repeat(ref_pos[:, -1:], K + 1, axis=1)], axis=1)
    half = np.arange(1, K + 1) / 2.0
    half_lo = np.floor(half).astype(int)
    half_frac = (half - half_lo)[None, :, None]
    wp_times = np.asarray(reference.waypoint_times, dtype=float) - float(reference.t[0])
    wp_pos = np.asarray(reference.waypoint_pos, dtype=float)
    wp_mask = np.asarray(reference.waypoint_mask, dtype=bool)
    n = ref_pos.shape[0]
    W = settings.max_waypoints

    def inputs(k: int) -> StepInputs:
        track = padded[:, k + 1:k + K + 1]
        lo = padded[:, k + half_lo]
        slow = lo + half_frac * (padded[:, k + half_lo + 1] - lo)
        rel = wp_times - k * dt
        # The flown position at rel needs knots up to 2 on either side of its interval; nearer
        # waypoints were enforced by the previous solves.
        slots = np.flatnonzero((rel > 2 * dt * (1 + 1e-9)) & (rel <= (K - 2) * dt))[:W]
        rows = np.zeros((W, K + 1))
        target = np.zeros((n, W, 3))
        mask = np.zeros((n, W), dtype=bool)
        if slots.size:
            rows[:slots.size] = interpolation_weights(rel[slots], dt, K + 1)
            target[:, :slots.size] = wp_pos[:, slots]
            mask[:, :slots.size] = wp_mask[:, slots]
        return StepInputs(track=np.swapaxes(track, 1, 2), slow=np.swapaxes(slow, 1, 2), wp_rows=rows,
                          wp_target=np.swapaxes(target, 1, 2), wp_mask=mask)

    return inputs, n_steps


def filter_reference(reference: Reference, config: SwarmConfig, progress: Progress | None = None) -> Trajectories:
    """Make a reference safe: the distributed receding-horizon safety filter (DESIGN §6).

    Args:
        reference: what the choreography asks for (positions at any rate from ``t[0]``, which
            may be < 0 for a take-off before the song; waypoints at beat times). The drones start
            where it starts, at rest.
        config: the swarm (arena, envelope, limits, filter settings).
        progress: called as ``progress(step, n_steps)`` after every control step.

    Returns:
        The trajectories as flown: dense (≥ 100 Hz) C² positions/velocities/accelerations, the
        references sent at the control rate, and per-step solver statistics. Whether they are
        safe is for :func:`swarmgpt.safety.certify` to say.

    Raises:
        SafetyInputError: a reference that does not fit the configuration.
        ConfigError: a start outside the arena.
    """
    _check_inputs(reference, config)
    settings = solver_settings(config)
    data = HorizonData(*(jnp.asarray(a) for a in build_horizon(settings)))
    ref_pos = _control_rate_reference(reference, config.filter.rate_hz)
    spread_m = np.zeros(config.n_drones)
    if config.filter.spread_crossings:
        spread = _spread(reference, ref_pos, config, settings)
        ref_pos, spread_m = spread.pos, spread.offset_m
    inputs_at, n_steps = _step_inputs_builder(reference, ref_pos, settings)

    start = np.asarray(reference.pos[:, 0], dtype=float)
    state = initial_state(data, start, inputs_at(0).track)
    n = config.n_drones
    knots = np.empty((n, n_steps + 1, 3))
    knots[:, 0] = start
    applied = np.empty((n, n_steps, 3, 2))
    iterations = np.empty((n_steps, n), dtype=int)
    converged = np.empty((n_steps, n), dtype=bool)
    residual = np.empty((n_steps, n))
    fallback = np.empty((n_steps, n), dtype=int)
    crowded = np.empty((n_steps, n), dtype=bool)
    for k in range(n_steps):
        state, stats = _filter_step_jit(data, settings, state, inputs_at(k))
        stats = jax.device_get(stats)
        knots[:, k + 1] = stats.position
        applied[:, k] = stats.applied
        iterations[k], converged[k], residual[k], fallback[k], crowded[k] = (
            stats.iterations, stats.converged, stats.score, stats.fallback, stats.crowded)
        if progress is not None:
            progress(k + 1, n_steps)

    # Before the show the drones hover (p_{−2} = p_{−1} = p_0); the last plan's prediction p_{S+1}
    # closes the final interval.
    padded = np.concatenate([knots[:, :1], knots[:, :1], knots, np.asarray(state.plans[:, :, 1])[:, None]], axis=1)
    samples_per_step = math.ceil(MIN_DENSE_RATE_HZ * settings.dt - 1e-9)
    pos, vel, acc = dense_from_knots(padded, settings.dt, samples_per_step)
    rate = samples_per_step / settings.dt
    return Trajectories(
        rate_hz=rate, t=float(reference.t[0]) + np.arange(pos.shape[1]) / rate, pos=pos, vel=vel, acc=acc,
        control_rate_hz=float(config.filter.rate_hz),
        ref_pos=applied[:, :, :, 0].copy(), ref_vel=applied[:, :, :, 1].copy(),
        iterations=iterations, converged=converged, residual=residual, fallback=fallback, crowded=crowded,
        phases=None if reference.phases is None else np.asarray(reference.phases, dtype=float),
        spread_m=spread_m)
