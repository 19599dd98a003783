"""Alternating-minimisation (AMSwarm-style) solver of one drone's horizon problem, in JAX.

Every constraint family f is written as G_f ζ + c_f = h_f with h_f an auxiliary vector that must
lie in the family's set (a point for waypoints, a box, a ball, an annulus, the outside of a unit
ball). One iteration, with ρ growing geometrically:

1. ζ ← argmin cost(ζ) + Σ_f ρ/2 ‖G_f ζ + c_f − h_f + λ_f/ρ‖²   (three 8 × 8 solves, one per axis)
2. h_f ← Proj_f(G_f ζ + c_f + λ_f/ρ)
3. λ_f ← λ_f + ρ (G_f ζ + c_f − h_f)

and it stops when every family's residual ‖G_f ζ + c_f − h_f‖∞ is under its tolerance. The
linear solve uses the structure of the problem: per axis the matrix is H + ρ S with H the cost
Hessian (constant) and S = Σ_f G_fᵀG_f (constant within a solve: all neighbours share one G, so
their terms sum), so one eigendecomposition of L⁻¹ S L⁻ᵀ per axis and solve turns every
iteration's solve into two 8 × 8 products, whatever ρ is.

All functions are pure and jit-able; shapes are fixed (neighbours and waypoints are masked).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swarmgpt.config import GRAVITY
from swarmgpt.safety.problem import HorizonData, SolverSettings, limit_penalty_weights
from swarmgpt.safety.projections import (project_annulus, project_ball, project_box,
                                         project_outside_unit_ball)


class DroneProblem(NamedTuple):
    """One drone's inputs for one solve (K = horizon, W = waypoint slots, M = neighbour slots).

    x0: start state per axis [p, v], shape (3, 2).
    pin: p_ref, ṗ_ref, p̈_ref at τ = 0 fixed by the previous plan, shape (3, 3).
    track: reference positions at knots 1 … K, shape (3, K), m.
    wp_rows: weights over knots 0 … K of the flown position at each waypoint slot, shape (W, K+1).
    wp_target: waypoint positions, shape (3, W), m. wp_mask: enforced slots, shape (W,), bool.
    wp_soft: how strongly each slot is pulled towards its target by a fixed quadratic cost instead,
        as a share of ``settings.w_soft_waypoint``, shape (W,) (bool: all or nothing).
    nb_knots: neighbours' predicted knots, shape (M, 3, K+1), m. nb_mask: real neighbours, (M,).
    warm: warm-start Bernstein coefficients, shape (3, 11).
    """

    x0: jax.Array
    pin: jax.Array
    track: jax.Array
    wp_rows: jax.Array
    wp_target: jax.Array
    wp_mask: jax.Array
    wp_soft: jax.Array
    nb_knots: jax.Array
    nb_mask: jax.Array
    warm: jax.Array


class SolveResult(NamedTuple):
    """zeta (3, 11) Bernstein coefficients; knots (3, K+1) predicted positions, m; iterations;
    converged; score = max over families of residual / tolerance (≤ 1 iff converged);
    residuals (6,) per family (waypoint, box, speed, accel, thrust, collision) of the best iterate,
    relative to their tolerances."""

    zeta: jax.Array
    knots: jax.Array
    iterations: jax.Array
    converged: jax.Array
    score: jax.Array
    residuals: jax.Array


class _Families(NamedTuple):
    """Per-family arrays (values, auxiliaries or multipliers), all in the families' own units."""

    waypoint: jax.Array  # (3, W)
    box: jax.Array  # (3, R)
    speed: jax.Array  # (3, R)
    accel: jax.Array  # (3, R)
    thrust: jax.Array  # (3, R), on a + g e_z
    collision: jax.Array  # (M, 3, R), Θ′-scaled


def _knot_values(knots, wp_rows, nb_knots, data: HorizonData, settings: SolverSettings) -> _Families:
    """Every constraint family on knot positions ``knots`` (3, K+1), against neighbours' knots
    ``nb_knots`` (M, 3, K+1)."""
    pos = knots @ data.rows_pos.T
    acc = knots @ data.rows_acc.T
    theta = jnp.asarray(settings.theta)[:, None]
    return _Families(
        waypoint=knots @ wp_rows.T, box=pos, speed=knots @ data.rows_vel.T, accel=acc,
        thrust=acc + jnp.array([0.0, 0.0, GRAVITY])[:, None],
        collision=(pos[None] - nb_knots @ data.rows_pos.T) / theta[None])


def _linear_values(eta, G_wp, data: HorizonData, settings: SolverSettings) -> _Families:
    """The part of every family that varies with η (3, n); the rest is ``SolveContext.base``."""
    pos = jnp.einsum("arn,an->ar", data.G_pos, eta)
    acc = jnp.einsum("arn,an->ar", data.G_acc, eta)
    theta = jnp.asarray(settings.theta)[:, None]
    return _Families(waypoint=jnp.einsum("awn,an->aw", G_wp, eta), box=pos,
                     speed=jnp.einsum("arn,an->ar", data.G_vel, eta), accel=acc, thrust=acc,
                     collision=jnp.broadcast_to(pos / theta, (1,) + pos.shape))


def _family_values(eta, ctx: "SolveContext", data: HorizonData, settings: SolverSettings) -> _Families:
    """Every constraint family at η: the linear part plus its value at η = 0."""
    return jax.tree_util.tree_map(jnp.add, _linear_values(eta, ctx.G_wp, data, settings), ctx.base)


def _family_adjoint(y: _Families, G_wp, data: HorizonData, settings: SolverSettings):
    """Transpose of :func:`_linear_values`: the η-space vector (3, n) Σ_f G_fᵀ y_f."""
    theta = jnp.asarray(settings.theta)[:, None]
    position = y.box + jnp.sum(y.collision, axis=0) / theta
    return (jnp.einsum("awn,aw->an", G_wp, y.waypoint)
            + jnp.einsum("arn,ar->an", data.G_pos, position)
            + jnp.einsum("arn,ar->an", data.G_vel, y.speed)
            + jnp.einsum("arn,ar->an", data.G_acc, y.accel + y.thrust))


def _project(v: _Families, problem: DroneProblem, settings: SolverSettings) -> _Families:
    lo = jnp.asarray(settings.box_lo)[:, None]
    hi = jnp.asarray(settings.box_hi)[:, None]
    # Projections act on 3-vectors: families are stored (3, R), so transpose around them.
    return _Families(
        waypoint=problem.wp_target,
        box=project_box(v.box, lo, hi),
        speed=project_ball(v.speed.T, settings.v_max).T,
        accel=project_ball(v.accel.T, settings.a_max).T,
        thrust=project_annulus(v.thrust.T, settings.thrust_min, settings.thrust_max).T,
        collision=jnp.swapaxes(project_outside_unit_ball(jnp.swapaxes(v.collision, 1, 2), settings.swerve),
                               1, 2),
    )


def _masks(problem: DroneProblem) -> _Families:
    """1 where a family entry is enforced, 0 where it is a padding slot."""
    one = jnp.ones(())
    return _Families(
        waypoint=problem.wp_mask.astype(float)[None, :],
        box=one, speed=one, accel=one, thrust=one,
        collision=problem.nb_mask.astype(float)[:, None, None],
    )


def penalty_weights(settings: SolverSettings) -> _Families:
    """Relative penalty weight of each family (the limits': :func:`limit_penalty_weights`)."""
    box, speed, accel = limit_penalty_weights()
    return _Families(waypoint=settings.w_waypoint, box=box, speed=speed, accel=accel, thrust=accel,
                     collision=settings.w_collision)


def _residuals(values: _Families, aux: _Families, masks: _Families) -> jax.Array:
    """Largest residual of each family: component-wise for waypoint/box, vector norm otherwise.
    Shape (6,)."""
    diff = jax.tree_util.tree_map(lambda v, h, m: (v - h) * m, values, aux, masks)
    return jnp.stack([
        jnp.max(jnp.abs(diff.waypoint), initial=0.0),
        jnp.max(jnp.abs(diff.box)),
        jnp.max(jnp.linalg.norm(diff.speed, axis=0)),
        jnp.max(jnp.linalg.norm(diff.accel, axis=0)),
        jnp.max(jnp.linalg.norm(diff.thrust, axis=0)),
        jnp.max(jnp.linalg.norm(diff.collision, axis=1), initial=0.0),
    ])


def plan_violation(data: HorizonData, problem: DroneProblem, settings: SolverSettings, zeta: jax.Array,
                   committed_only: bool = True) -> jax.Array:
    """How far the plan ``zeta`` (3, 11) breaks each family (enforced waypoints; box, speed,
    acceleration, thrust and collision with the neighbours' current plans, on the committed rows
    ``data.committed_*`` or on every constraint row), relative to the family's tolerance;
    shape (6,), in the order of :class:`SolveResult` residuals, ≤ 1 where it keeps the family's
    limit. It measures the plan itself (its distance to each set), not a solver residual."""
    knots = knots_of_plan(data, problem, zeta)
    rows = ((data.committed_pos, data.committed_vel, data.committed_acc) if committed_only
            else (data.rows_pos, data.rows_vel, data.rows_acc))
    values = _knot_values(knots, problem.wp_rows, problem.nb_knots, data._replace(
        rows_pos=rows[0], rows_vel=rows[1], rows_acc=rows[2]), settings)
    lo, hi = jnp.asarray(settings.box_lo)[:, None], jnp.asarray(settings.box_hi)[:, None]
    thrust = jnp.linalg.norm(values.thrust, axis=0)
    gaps = jnp.stack([
        jnp.max(jnp.abs(values.waypoint - problem.wp_target) * problem.wp_mask[None, :], initial=0.0),
        jnp.max(jnp.maximum(jnp.maximum(lo - values.box, values.box - hi), 0.0)),
        jnp.max(jnp.maximum(jnp.linalg.norm(values.speed, axis=0) - settings.v_max, 0.0)),
        jnp.max(jnp.maximum(jnp.linalg.norm(values.accel, axis=0) - settings.a_max, 0.0)),
        jnp.max(jnp.maximum(jnp.maximum(thrust - settings.thrust_max, settings.thrust_min - thrust), 0.0)),
        jnp.max(jnp.maximum(1.0 - jnp.linalg.norm(values.collision, axis=1), 0.0)
                * problem.nb_mask[:, None], initial=0.0),
    ])
    return gaps / _tolerances(settings)


def knots_of_plan(data: HorizonData, problem: DroneProblem, zeta: jax.Array) -> jax.Array:
    """Predicted knot positions (3, K+1) of the plan ``zeta`` (3, 11), which must meet the
    problem's pinned values (as the shifted previous plan does)."""
    eta = (zeta - jnp.einsum("zp,ap->az", data.pin_inverse, problem.pin)) @ data.null
    return jnp.einsum("akn,an->ak", data.P_eta, eta) + knot_offset(data, problem)


def knot_offset(data: HorizonData, problem: DroneProblem) -> jax.Array:
    """Knot positions (3, K+1) at η = 0: what the pinned values and the start state alone give."""
    return (jnp.einsum("akp,ap->ak", data.P_pin, problem.pin)
            + jnp.einsum("akx,ax->ak", data.P_x0, problem.x0))


def waypoint_combinations(n_slots: int) -> np.ndarray:
    """The waypoint combinations the reach bound checks, shape (P, W): each slot alone, then the
    difference of every pair of slots (the way between two beats), P = W + W(W − 1)/2."""
    rows = [np.eye(n_slots)[w] for w in range(n_slots)]
    rows += [np.eye(n_slots)[b] - np.eye(n_slots)[a] for a in range(n_slots) for b in range(a + 1, n_slots)]
    return np.array(rows)


def waypoints_out_of_reach(data: HorizonData, problem: DroneProblem, settings: SolverSettings) -> jax.Array:
    """Which combinations of enforced waypoints (:func:`waypoint_combinations`) no converged solve
    can meet: shape (P,), bool.

    A converged plan keeps every speed row within v_max + tol_speed (its residual) and every
    enforced waypoint within tol_waypoint per axis. Written through its speed rows
    (:func:`swarmgpt.safety.problem.speed_row_representation`), the flown position at a
    waypoint, and the way between two waypoints, then lie within a known distance of a centre
    (per axis, and as a vector) whatever the plan: a target (a beat, or the step from one beat to
    the next) farther than that, by more than the tolerances, cannot be met, so the attempt that
    enforces it can only fail. Sound, not sharp: the room, acceleration and neighbours are
    ignored, so a waypoint reported reachable may still be missed.
    """
    combos = jnp.asarray(waypoint_combinations(problem.wp_mask.shape[0]))
    offset = knot_offset(data, problem)
    centre = jnp.einsum("pw,wk,akj,aj->ap", combos, problem.wp_rows, data.reach_offset, offset)
    weights = jnp.abs(jnp.einsum("pw,wk,akr->apr", combos, problem.wp_rows, data.reach_speed))  # (3, P, R)
    speed = settings.v_max + settings.tol_speed
    tolerance = settings.tol_waypoint * jnp.sum(jnp.abs(combos), axis=1)  # per axis, (P,)
    gap = jnp.abs(problem.wp_target @ combos.T - centre)  # (3, P)
    # Per axis, each speed row's component is within the bound; as a vector, the whole speed row
    # is (the bound on the distance: the largest of an entry's three axis weights times the row's
    # speed). The vector test is up to √3 sharper for a beat off the axes.
    per_axis = jnp.any(_beyond(gap, speed * jnp.sum(weights, axis=-1) + tolerance), axis=0)
    as_vector = _beyond(jnp.linalg.norm(gap, axis=0),
                        speed * jnp.sum(jnp.max(weights, axis=0), axis=-1) + np.sqrt(3.0) * tolerance)
    enforced = jnp.all(problem.wp_mask[None, :] | (combos == 0), axis=1)
    return (per_axis | as_vector) & enforced & data.reach_bounded


def _beyond(distance, reach):
    """distance > reach, with a relative slack for rounding in the bound itself (never a
    reachable target)."""
    return distance > reach * (1 + 1e-6) + 1e-9


def _tolerances(settings: SolverSettings) -> jax.Array:
    return jnp.array([settings.tol_waypoint, settings.tol_box, settings.tol_speed,
                      settings.tol_accel, settings.tol_accel, settings.tol_collision])


def penalty_matrix(data: HorizonData, problem: DroneProblem, settings: SolverSettings) -> jax.Array:
    """S = Σ_f G_fᵀG_f per axis for this drone (masked waypoints and neighbours), shape (3, n, n)."""
    G_wp = jnp.einsum("wk,akn->awn", problem.wp_rows, data.P_eta)
    S_wp = jnp.einsum("awn,w,awm->anm", G_wp, problem.wp_mask.astype(float), G_wp)
    n_neighbours = jnp.sum(problem.nb_mask.astype(float))
    theta = jnp.asarray(settings.theta)
    return (data.S_fixed + settings.w_waypoint * S_wp
            + settings.w_collision * n_neighbours * data.S_pos / (theta**2)[:, None, None])


def linear_cost(data: HorizonData, problem: DroneProblem, offset, settings: SolverSettings) -> jax.Array:
    """Gradient of the cost at η = 0, shape (3, n); ``offset`` = knot positions at η = 0 (3, K+1)."""
    on_knots = jnp.zeros_like(offset)
    on_knots = on_knots.at[:, 1:].add(settings.w_track * (offset[:, 1:] - problem.track))
    on_knots = on_knots + settings.w_smooth * (offset @ data.rows_smooth.T) @ data.rows_smooth
    return (jnp.einsum("akn,ak->an", data.P_eta, on_knots)
            + jnp.einsum("anp,ap->an", data.input_smooth, problem.pin))


class Iterate(NamedTuple):
    """Solver state between iterations (η per axis (3, n), auxiliaries, multipliers, ρ, stats)."""

    eta: jax.Array
    aux: _Families
    lam: _Families
    rho: jax.Array
    iteration: jax.Array
    score: jax.Array
    step: jax.Array
    best_eta: jax.Array
    best_score: jax.Array
    best_residuals: jax.Array


class SolveContext(NamedTuple):
    """What stays fixed during one solve: knot offsets (3, K+1) at η = 0, the cost gradient there
    (3, n), the per-axis factorisation M(ρ)⁻¹ = T diag(1/(1+ρμ)) Tᵀ, the families' values at
    η = 0 (``base``), the waypoint rows as maps from η (3, W, n)."""

    offset: jax.Array
    gradient0: jax.Array
    mu: jax.Array
    T: jax.Array
    base: _Families
    zeta_pinned: jax.Array
    G_wp: jax.Array


def prepare(data: HorizonData, problem: DroneProblem, settings: SolverSettings) -> SolveContext:
    """Everything one solve reuses across iterations (one 8 × 8 eigendecomposition per axis)."""
    offset = knot_offset(data, problem)
    # Softened waypoints are a fixed quadratic cost: they join the Hessian, not the penalties.
    G_wp = jnp.einsum("wk,akn->awn", problem.wp_rows, data.P_eta)
    soft = settings.w_soft_waypoint * problem.wp_soft.astype(float)
    hessian = data.hessian + jnp.einsum("awn,w,awm->anm", G_wp, soft, G_wp)
    miss = offset @ problem.wp_rows.T - problem.wp_target  # (3, W) at η = 0
    gradient0 = linear_cost(data, problem, offset, settings) + jnp.einsum("awn,w,aw->an", G_wp, soft, miss)
    chol_inverse = jnp.linalg.inv(jnp.linalg.cholesky(hessian))
    S = penalty_matrix(data, problem, settings)
    mu, U = jnp.linalg.eigh(chol_inverse @ S @ jnp.swapaxes(chol_inverse, 1, 2))
    return SolveContext(
        offset=offset, gradient0=gradient0, mu=mu,
        T=jnp.swapaxes(chol_inverse, 1, 2) @ U,
        base=_knot_values(offset, problem.wp_rows, problem.nb_knots, data, settings),
        zeta_pinned=jnp.einsum("zp,ap->az", data.pin_inverse, problem.pin), G_wp=G_wp)


def _knots(data: HorizonData, ctx: SolveContext, eta):
    return jnp.einsum("akn,an->ak", data.P_eta, eta) + ctx.offset


def _relative_residuals(values, aux, problem, settings):
    return _residuals(values, aux, _masks(problem)) / _tolerances(settings)


def initial_iterate(data: HorizonData, problem: DroneProblem, settings: SolverSettings,
                    ctx: SolveContext, start: jax.Array | None = None) -> Iterate:
    """The warm start: η from ``start`` (3, 11), by default the shifted previous plan,
    auxiliaries projected, multipliers 0. The best iterate so far is the shifted previous plan
    (see :func:`solve`)."""
    eta0 = (problem.warm - ctx.zeta_pinned) @ data.null
    values0 = _family_values(eta0, ctx, data, settings)
    aux0 = _project(values0, problem, settings)
    residuals0 = _relative_residuals(values0, aux0, problem, settings)
    if start is not None:
        eta_start = (start - ctx.zeta_pinned) @ data.null
        aux_start = _project(_family_values(eta_start, ctx, data, settings), problem, settings)
    else:
        eta_start, aux_start = eta0, aux0
    return Iterate(eta=eta_start, aux=aux_start, lam=jax.tree_util.tree_map(jnp.zeros_like, values0),
                   rho=jnp.asarray(settings.rho_start), iteration=jnp.asarray(0),
                   score=jnp.max(residuals0), step=jnp.asarray(jnp.inf), best_eta=eta0,
                   best_score=jnp.max(residuals0), best_residuals=residuals0)


def am_iteration(data: HorizonData, problem: DroneProblem, settings: SolverSettings,
                 ctx: SolveContext, it: Iterate) -> Iterate:
    """One alternating-minimisation iteration: linear solve, projections, multipliers, ρ."""
    rho = it.rho
    masks, weights = _masks(problem), penalty_weights(settings)
    target = jax.tree_util.tree_map(lambda h, c, lam, m, w: (rho * w * (h - c) - lam) * m,
                                    it.aux, ctx.base, it.lam, masks, weights)
    rhs = -ctx.gradient0 + _family_adjoint(target, ctx.G_wp, data, settings)
    eta = jnp.einsum("anm,am->an", ctx.T, jnp.einsum("anm,an->am", ctx.T, rhs) / (1.0 + rho * ctx.mu))
    values = _family_values(eta, ctx, data, settings)
    shifted = jax.tree_util.tree_map(lambda v, lam, w: v + lam / (rho * w), values, it.lam, weights)
    aux = _project(shifted, problem, settings)
    lam = jax.tree_util.tree_map(lambda lam, v, h, m, w: (lam + rho * w * (v - h)) * m,
                                 it.lam, values, aux, masks, weights)
    residuals = _relative_residuals(values, aux, problem, settings)
    score = jnp.max(residuals)
    step = jnp.max(jnp.abs(jnp.einsum("akn,an->ak", data.P_eta, eta - it.eta)))
    # Every feasible iterate beats the earlier ones: the iterations also descend the cost, and
    # keeping the first feasible one would keep a feasible warm start (a drone stuck hovering)
    # however far the cost has pulled the plan since.
    better = (score <= 1.0) | (score < it.best_score)
    return Iterate(eta=eta, aux=aux, lam=lam,
                   rho=jnp.minimum(rho * settings.rho_growth, settings.rho_max),
                   iteration=it.iteration + 1, score=score, step=step,
                   best_eta=jnp.where(better, eta, it.best_eta),
                   best_score=jnp.where(better, score, it.best_score),
                   best_residuals=jnp.where(better, residuals, it.best_residuals))


def solve(data: HorizonData, problem: DroneProblem, settings: SolverSettings,
          start: jax.Array | None = None, iterations: jax.Array | int | None = None) -> SolveResult:
    """Solve one drone's horizon problem; returns the best iterate found, the shifted previous
    plan if none beats it. Iterates start from ``start`` (3, 11) (default that plan): a fallback
    starts where the attempt before it got to, which is nearer its answer than the old plan.
    At most ``iterations`` iterations (default ``settings.max_iterations``; may be traced)."""
    ctx = prepare(data, problem, settings)
    limit = settings.max_iterations if iterations is None else iterations

    def keep_going(it: Iterate):
        settled = (it.score <= 1.0) & (it.step <= settings.tol_step)
        return ~settled & (it.iteration < limit)

    final = jax.lax.while_loop(keep_going, lambda it: am_iteration(data, problem, settings, ctx, it),
                               initial_iterate(data, problem, settings, ctx, start))
    zeta = ctx.zeta_pinned + final.best_eta @ data.null.T
    return SolveResult(zeta=zeta, knots=_knots(data, ctx, final.best_eta), iterations=final.iteration,
                       converged=final.best_score <= 1.0, score=final.best_score,
                       residuals=final.best_residuals)
