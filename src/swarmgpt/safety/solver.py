"""Alternating-minimisation (AMSwarm-style) solver of one drone's horizon problem, in JAX.

Every constraint family f is written as G_f ζ + c_f = h_f with h_f an auxiliary vector that must
lie in the family's set (a point for waypoints, a box, a ball, an annulus, the outside of a unit
ball). One iteration, with ρ growing geometrically:

1. ζ ← argmin cost(ζ) + Σ_f ρ/2 ‖G_f ζ + c_f − h_f + λ_f/ρ‖²   (three 8 × 8 solves, one per axis)
2. h_f ← Proj_f(v_f + λ_f/ρ) with v_f = α (G_f ζ + c_f) + (1 − α) h_f (over-relaxed, α = 1.5)
3. λ_f ← λ_f + ρ (v_f − h_f)

and it stops when every family's residual ‖G_f ζ + c_f − h_f‖∞ is under its tolerance. The
linear solve uses the structure of the problem: per axis the matrix is H + ρ S with H the cost
Hessian (constant) and S = Σ_f G_fᵀG_f (constant within a solve: all neighbours share one G, so
their terms sum), so one eigendecomposition of L⁻¹ S L⁻ᵀ per axis and solve turns every
iteration's solve into a scaling of its eigen-coordinates z (η = T z), whatever ρ is. With
every family's distinct rows stacked into one map from z (the lift, :class:`SolveContext`,
each row once: :class:`_Layout`), an iteration is two products, the transpose of the lift's
constrained rows on the targets and the lift on z, and a few elementwise loops over the
families stacked as two grids (:class:`_Grid`).

All functions are pure and jit-able; shapes are fixed (neighbours and waypoints are masked).
Nothing in the iteration calls a library (LAPACK stays in :func:`prepare`): XLA then compiles
the whole loop as one kernel (``swarmgpt.XLA_SMALL_LOOP_BYTES``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swarmgpt.config import GRAVITY
from swarmgpt.safety.problem import HorizonData, SolverSettings, limit_penalty_weights
from swarmgpt.safety.projections import project_annulus, project_box, project_outside_unit_ball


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


#: Slots of the rows grid (:class:`_Grid`): the families on the constraint rows (the waypoints on
#: the first W), then η itself and the η-part of the knot positions, which no family constrains
#: (mask 0: they ride along so that one product with the lift gives η and the step test too).
_WAYPOINT, _BOX, _SPEED, _ACCEL, _THRUST, _ETA, _KNOTS = range(7)
_SLOTS = 7


class _Grid(NamedTuple):
    """Family entries of one iterate (values, auxiliaries, multipliers or constants), components
    first so that every operation is one contiguous loop over all families of a kind. B is the
    slot width: max(W, R, K+1, n), entries past a slot's own count are padding (mask 0).

    rows: (3, 7, B), the slots above, the families on the R constraint rows of each axis.
    collision: (3, M, B), Θ′-scaled, one slot per neighbour.
    """

    rows: jax.Array
    collision: jax.Array


def _slot_width(data: HorizonData, problem: DroneProblem) -> int:
    """B: room for the waypoints, the constraint rows, the knots and η in one slot each."""
    return max(problem.wp_mask.shape[0], data.rows_pos.shape[0], data.P_eta.shape[1], data.P_eta.shape[2])


def _pad(x: jax.Array, width: int, axis: int = -1) -> jax.Array:
    """``x`` zero-padded on ``axis`` to ``width`` entries."""
    widths = [(0, 0)] * x.ndim
    widths[axis] = (0, width - x.shape[axis])
    return jnp.pad(x, widths)


#: The lift's row segments, in order: the constrained rows (waypoint, position, velocity and
#: acceleration; the thrust slot reads the acceleration's), then η and the knots.
_LIFT_SLOTS = (_WAYPOINT, _BOX, _SPEED, _ACCEL, _ETA, _KNOTS)


class _Layout(NamedTuple):
    """How the rows grid's slots sit among the lift's distinct rows.

    The lift holds each row once, C = W + 3R + n + (K+1) of them: the waypoint, position,
    velocity and acceleration rows, then η and the knots. The grid repeats the acceleration
    rows (acceleration and thrust) and pads every slot to B, so a product over the grid would
    do 7B rows of work where C are distinct (441 against 251 with the defaults); the first
    ``constrained`` = W + 3R rows are the only ones with targets.

    counts: real entries per grid slot (W, R, R, R, R, n, K+1); width: B.
    """

    counts: tuple[int, ...]
    width: int

    @property
    def starts(self) -> dict[int, int]:
        """Each grid slot's first row in the lift (:data:`_LIFT_SLOTS`)."""
        ends = np.cumsum([self.counts[s] for s in _LIFT_SLOTS])
        starts = {slot: int(end - self.counts[slot]) for slot, end in zip(_LIFT_SLOTS, ends)}
        return {**starts, _THRUST: starts[_ACCEL]}

    @property
    def constrained(self) -> int:
        return self.starts[_ETA]


def _layout(data: HorizonData, problem: DroneProblem) -> _Layout:
    """The layout of this problem's shapes."""
    R = data.rows_pos.shape[0]
    return _Layout((problem.wp_mask.shape[0], R, R, R, R, data.P_eta.shape[2], data.P_eta.shape[1]),
                   _slot_width(data, problem))


def _expand(lifted: jax.Array, layout: _Layout) -> jax.Array:
    """The rows grid (3, 7, B) of the lift's rows ``lifted`` (3, C) (static slices: XLA's
    gathers cost more than the products they would save)."""
    starts = layout.starts
    slots = [_pad(lifted[:, starts[s]:starts[s] + count], layout.width) for s, count in enumerate(layout.counts)]
    return jnp.stack(slots, axis=1)


def _gather_targets(targets: jax.Array, layout: _Layout) -> jax.Array:
    """The targets of the grid (3, 7, B) on the lift's constrained rows (3, W + 3R): the
    transpose of :func:`_expand` there (the acceleration rows take the thrust slot's too)."""
    def on_lift_rows(slot):
        rows = targets[:, slot, :layout.counts[slot]]
        return rows + targets[:, _THRUST, :layout.counts[slot]] if slot == _ACCEL else rows

    return jnp.concatenate([on_lift_rows(slot) for slot in _LIFT_SLOTS[:_LIFT_SLOTS.index(_ETA)]], axis=1)


def stack_families(f: _Families, width: int) -> _Grid:
    """The families ``f`` laid out as a grid of slot width ``width`` (knot and η slots zero)."""
    zero = jnp.zeros_like(f.box)
    slots = [f.waypoint, f.box, f.speed, f.accel, f.thrust, zero, zero]
    return _Grid(rows=jnp.stack([_pad(s, width) for s in slots], axis=1),
                 collision=_pad(jnp.swapaxes(f.collision, 0, 1), width))


def split_families(data: HorizonData, problem: DroneProblem, grid: _Grid) -> _Families:
    """The families of a grid (the inverse of :func:`stack_families`)."""
    W, R = problem.wp_mask.shape[0], data.rows_pos.shape[0]
    return _Families(waypoint=grid.rows[:, _WAYPOINT, :W], box=grid.rows[:, _BOX, :R],
                     speed=grid.rows[:, _SPEED, :R], accel=grid.rows[:, _ACCEL, :R],
                     thrust=grid.rows[:, _THRUST, :R], collision=jnp.swapaxes(grid.collision[:, :, :R], 0, 1))


def _values(rows: jax.Array, ctx: "SolveContext", settings: SolverSettings) -> _Grid:
    """Every family's value at an iterate, from its linear rows (3, 7, B) (the lift applied to
    its z, or ``ctx.rows`` to its η)."""
    # Divisions cost far more than multiplications per entry, so scale by 1/Θ′ (3 divisions).
    scale = 1.0 / np.asarray(settings.theta)[:, None, None]
    return _Grid(rows=rows + ctx.base.rows, collision=rows[:, _BOX:_BOX + 1] * scale + ctx.base.collision)


def _row_targets(target: _Grid, settings: SolverSettings) -> jax.Array:
    """Transpose of :func:`_values`' linear part: the targets as weights of the lift's rows
    (3, 7, B); the neighbours' collision rows are all position rows, so their targets sum."""
    theta = jnp.asarray(settings.theta)[:, None, None]
    collision = jnp.sum(target.collision, axis=1, keepdims=True) / theta
    # Added through a 0/1 factor (exact: x + 0·y = x); a select of the slot timed slower.
    return target.rows + (np.arange(_SLOTS) == _BOX)[None, :, None] * collision


def _project(v: _Grid, ctx: "SolveContext", settings: SolverSettings) -> _Grid:
    """Every family's values projected onto its set (η and knot slots left as they are)."""
    slot = np.arange(_SLOTS)[None, :, None]
    lo = jnp.asarray(settings.box_lo)[:, None, None]
    hi = jnp.asarray(settings.box_hi)[:, None, None]
    # Speed and acceleration balls are shells of inner radius 0: one projection for the three.
    shell = (slot == _SPEED) | (slot == _ACCEL) | (slot == _THRUST)
    inner = np.where(slot == _THRUST, settings.thrust_min, 0.0)
    outer = np.select([slot == _SPEED, slot == _ACCEL, slot == _THRUST],
                      [settings.v_max, settings.a_max, settings.thrust_max], np.inf)
    rows = jnp.where(slot == _WAYPOINT, ctx.waypoints[:, None],
                     jnp.where(slot == _BOX, project_box(v.rows, lo, hi),
                               jnp.where(shell, project_annulus(v.rows, inner, outer, axis=0), v.rows)))
    return _Grid(rows=rows, collision=project_outside_unit_ball(v.collision, settings.swerve, axis=0))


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
    limits = limit_violation(knots, rows, settings)
    waypoint = jnp.max(jnp.abs(knots @ problem.wp_rows.T - problem.wp_target) * problem.wp_mask[None, :], initial=0.0)
    theta = jnp.asarray(settings.theta)[None, :, None]
    scaled = (knots @ rows[0].T - problem.nb_knots @ rows[0].T) / theta
    collision = jnp.max(jnp.maximum(1.0 - jnp.linalg.norm(scaled, axis=1), 0.0) * problem.nb_mask[:, None],
                        initial=0.0)
    return jnp.concatenate([waypoint[None] / settings.tol_waypoint, limits,
                            collision[None] / settings.tol_collision])


def limit_violation(knots: jax.Array, rows: tuple[jax.Array, jax.Array, jax.Array],
                    settings: SolverSettings) -> jax.Array:
    """How far the knots ``knots`` (3, K+1) break the room, speed, acceleration and thrust limits
    on the rows ``rows`` (flown position, velocity and acceleration weights, each (R, K+1)),
    relative to each family's tolerance: shape (4,), ≤ 1 where the limit is kept."""
    pos, vel, acc = (knots @ r.T for r in rows)
    lo, hi = jnp.asarray(settings.box_lo)[:, None], jnp.asarray(settings.box_hi)[:, None]
    thrust = jnp.linalg.norm(acc + jnp.array([0.0, 0.0, GRAVITY])[:, None], axis=0)
    gaps = jnp.stack([
        jnp.max(jnp.maximum(jnp.maximum(lo - pos, pos - hi), 0.0)),
        jnp.max(jnp.maximum(jnp.linalg.norm(vel, axis=0) - settings.v_max, 0.0)),
        jnp.max(jnp.maximum(jnp.linalg.norm(acc, axis=0) - settings.a_max, 0.0)),
        jnp.max(jnp.maximum(jnp.maximum(thrust - settings.thrust_max, settings.thrust_min - thrust), 0.0)),
    ])
    return gaps / _tolerances(settings)[1:5]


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


def _relative_residuals(values: _Grid, aux: _Grid, knots_before: jax.Array, ctx: "SolveContext",
                        settings: SolverSettings) -> tuple[jax.Array, jax.Array]:
    """Largest residual of each family relative to its tolerance, shape (6,) (component-wise for
    waypoint/box, vector norm otherwise), and the step: the largest change of a knot position
    since ``knots_before`` (3, B).

    All in one reduction over the rows grid's shape (7, B): the η slot, which has no family,
    takes the collision residuals (the largest over the neighbours), so that the families come
    in slot order, and the knot slot the knots' change. The maxima are taken of squares, and the
    square roots of the seven maxima only (exact: the square root is monotone)."""
    diff = jax.tree_util.tree_map(lambda v, h, m: (v - h) * m, values, aux, ctx.mask)
    slot = np.arange(_SLOTS)[:, None]
    rows = jnp.where(slot[None] == _KNOTS, values.rows - knots_before[:, None], diff.rows)
    squares = rows * rows
    collision = jnp.max(jnp.sum(diff.collision * diff.collision, axis=0), axis=0, initial=0.0)
    per_entry = jnp.where(np.isin(slot, [_WAYPOINT, _BOX, _KNOTS]), jnp.max(squares, axis=0),
                          jnp.where(slot == _ETA, collision, jnp.sum(squares, axis=0)))
    largest = jnp.sqrt(jnp.max(per_entry, axis=1))
    return largest[:_KNOTS] / _tolerances(settings), largest[_KNOTS]


class Iterate(NamedTuple):
    """Solver state between iterations: η per axis (3, n); auxiliaries and multipliers of every
    family as grids (:class:`_Grid`); ρ; stats; knots (3, B), the η-part of the iterate's knot
    positions (K+1, then padding) for the step test; the best iterate so far (its score is the
    largest of its residuals); mark, since: the score of the last progress and its iteration
    (:func:`solve`'s stall test)."""

    eta: jax.Array
    aux: _Grid
    lam: _Grid
    rho: jax.Array
    iteration: jax.Array
    score: jax.Array
    step: jax.Array
    knots: jax.Array
    best_eta: jax.Array
    best_residuals: jax.Array
    mark: jax.Array
    since: jax.Array


class SolveContext(NamedTuple):
    """What stays fixed during one solve (grids of slot width B, see :class:`_Grid`).

    offset: knot positions at η = 0, (3, K+1). zeta_pinned: ζ at η = 0, (3, 11).
    rows: the rows grid's distinct linear rows as a map from η, (3, C, n) (:class:`_Layout`):
        waypoint, position, velocity and acceleration rows, the identity and P_eta.
    mu, lift, gradient: the per-axis factorisation M(ρ)⁻¹ = T diag(1/(1+ρμ)) Tᵀ, μ (3, n), in
        its eigen-coordinates z (η = T z): lift = rows T (3, C, n) and the cost gradient at
        η = 0 as Tᵀ ∇ (3, n). An iteration then needs one product with the transpose of the
        lift's constrained rows (the right-hand side) and one with the lift (every row, the
        knots and η), whatever ρ is. lift_constrained: those rows, (3, W + 3R, n), kept apart:
        sliced inside the loop, they were copied at every iteration.
    base: the families' values at η = 0. weight: each entry's penalty weight
        (:func:`penalty_weights`, broadcast). mask: 1 where an entry is enforced, 0 on padding
        and on the knot and η slots. All grids.
    waypoints: the waypoint targets, (3, B).
    """

    offset: jax.Array
    zeta_pinned: jax.Array
    rows: jax.Array
    mu: jax.Array
    lift: jax.Array
    lift_constrained: jax.Array
    gradient: jax.Array
    base: _Grid
    weight: _Grid
    mask: _Grid
    waypoints: jax.Array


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
    T = jnp.swapaxes(chol_inverse, 1, 2) @ U
    layout = _layout(data, problem)
    width = layout.width
    identity = jnp.broadcast_to(jnp.eye(T.shape[2]), T.shape)
    maps = {_WAYPOINT: G_wp, _BOX: data.G_pos, _SPEED: data.G_vel, _ACCEL: data.G_acc, _ETA: identity,
            _KNOTS: data.P_eta}
    rows = jnp.concatenate([maps[slot] for slot in _LIFT_SLOTS], axis=1)
    families = _knot_values(offset, problem.wp_rows, problem.nb_knots, data, settings)
    w = penalty_weights(settings)
    # The η and knot slots are masked: any weight but 0 (λ/(ρw) must stay 0 there) will do.
    weight = _Grid(rows=jnp.stack([w.waypoint, w.box, w.speed, w.accel, w.thrust, 1.0, 1.0])[None, :, None],
                   collision=jnp.asarray(w.collision))
    masks = jax.tree_util.tree_map(lambda m, v: jnp.broadcast_to(m, v.shape), _masks(problem), families)
    mask = stack_families(masks, width)
    lift = jnp.einsum("acn,anm->acm", rows, T)
    return SolveContext(
        offset=offset, zeta_pinned=jnp.einsum("zp,ap->az", data.pin_inverse, problem.pin), rows=rows, mu=mu,
        lift=lift, lift_constrained=lift[:, :layout.constrained],
        gradient=jnp.einsum("anm,an->am", T, gradient0),
        base=stack_families(families, width), weight=weight, mask=mask, waypoints=_pad(problem.wp_target, width))


def initial_iterate(data: HorizonData, problem: DroneProblem, settings: SolverSettings,
                    ctx: SolveContext, start: jax.Array | None = None, rho_start=None) -> Iterate:
    """The warm start: η from ``start`` (3, 11), by default the shifted previous plan,
    auxiliaries projected, multipliers 0, ρ from ``rho_start`` (default ``settings.rho_start``).
    The best iterate so far is the shifted previous plan (see :func:`solve`)."""
    def at(zeta):
        eta = (zeta - ctx.zeta_pinned) @ data.null
        values = _values(_expand(jnp.einsum("acn,an->ac", ctx.rows, eta), _layout(data, problem)), ctx, settings)
        return eta, values, _project(values, ctx, settings)

    eta0, values0, aux0 = at(problem.warm)
    residuals0, _ = _relative_residuals(values0, aux0, values0.rows[:, _KNOTS], ctx, settings)
    eta_start, values_start, aux_start = (eta0, values0, aux0) if start is None else at(start)
    return Iterate(eta=eta_start, aux=aux_start, lam=jax.tree_util.tree_map(jnp.zeros_like, values0),
                   rho=jnp.asarray(settings.rho_start if rho_start is None else rho_start, dtype=float),
                   iteration=jnp.asarray(0),
                   score=jnp.max(residuals0), step=jnp.asarray(jnp.inf), knots=values_start.rows[:, _KNOTS],
                   best_eta=eta0, best_residuals=residuals0, mark=jnp.asarray(jnp.inf), since=jnp.asarray(0))


def am_iteration(data: HorizonData, problem: DroneProblem, settings: SolverSettings,
                 ctx: SolveContext, it: Iterate) -> Iterate:
    """One alternating-minimisation iteration: linear solve, projections, multipliers, ρ.

    The solve works in the eigen-coordinates z: Tᵀ of the right-hand side is the lift's
    transpose applied to the families' targets, and the lift applied to z gives every family's
    linear part, the knots and η in one product."""
    rho = it.rho
    target = jax.tree_util.tree_map(lambda h, c, lam, m, w: (rho * w * (h - c) - lam) * m,
                                    it.aux, ctx.base, it.lam, ctx.mask, ctx.weight)
    layout = _layout(data, problem)
    targets = _gather_targets(_row_targets(target, settings), layout)
    rhs = jnp.einsum("acn,ac->an", ctx.lift_constrained, targets) - ctx.gradient
    lifted = jnp.einsum("acn,an->ac", ctx.lift, rhs / (1.0 + rho * ctx.mu))
    values = _values(_expand(lifted, layout), ctx, settings)
    alpha = settings.relaxation
    relaxed = jax.tree_util.tree_map(lambda v, h: alpha * v + (1.0 - alpha) * h, values, it.aux)
    # One division per slot, not per entry (see _values).
    shifted = jax.tree_util.tree_map(lambda v, lam, w: v + lam * (1.0 / (rho * w)), relaxed, it.lam, ctx.weight)
    aux = _project(shifted, ctx, settings)
    lam = jax.tree_util.tree_map(lambda lam, v, h, m, w: (lam + rho * w * (v - h)) * m,
                                 it.lam, relaxed, aux, ctx.mask, ctx.weight)
    residuals, step = _relative_residuals(values, aux, it.knots, ctx, settings)
    score = jnp.max(residuals)
    eta = values.rows[:, _ETA, :data.P_eta.shape[2]]
    # Every feasible iterate beats the earlier ones: the iterations also descend the cost, and
    # keeping the first feasible one would keep a feasible warm start (a drone stuck hovering)
    # however far the cost has pulled the plan since.
    better = (score <= 1.0) | (score < jnp.max(it.best_residuals))
    # Progress is counted only once ρ is at its maximum (while it grows, the score may rise
    # before it falls) and never in a feasible tail, which the step test ends.
    progress = (rho < settings.rho_max) | (score <= 1.0) | (score < settings.stall_progress * it.mark)
    return Iterate(eta=eta, aux=aux, lam=lam,
                   rho=jnp.minimum(rho * settings.rho_growth, settings.rho_max),
                   iteration=it.iteration + 1, score=score, step=step, knots=values.rows[:, _KNOTS],
                   best_eta=jnp.where(better, eta, it.best_eta),
                   best_residuals=jnp.where(better, residuals, it.best_residuals),
                   mark=jnp.where(progress, score, it.mark), since=jnp.where(progress, it.iteration + 1, it.since))


def _knots(data: HorizonData, ctx: SolveContext, eta):
    return jnp.einsum("akn,an->ak", data.P_eta, eta) + ctx.offset


def solve(data: HorizonData, problem: DroneProblem, settings: SolverSettings,
          start: jax.Array | None = None, iterations: jax.Array | int | None = None,
          rho_start: jax.Array | float | None = None, patience: jax.Array | int | None = None) -> SolveResult:
    """Solve one drone's horizon problem; returns the best iterate found, the shifted previous
    plan if none beats it. Iterates start from ``start`` (3, 11) (default that plan): a fallback
    starts where the attempt before it got to, which is nearer its answer than the old plan.
    At most ``iterations`` iterations (default ``settings.max_iterations``; may be traced), with
    the penalty from ``rho_start`` (default ``settings.rho_start``; may be traced). With
    ``patience`` (may be traced; default: never), the solve also stops once ρ is at its maximum
    and its score has not fallen below ``settings.stall_progress`` of its last mark for that many
    iterations: stalled there, it does not start again."""
    ctx = prepare(data, problem, settings)
    limit = settings.max_iterations if iterations is None else iterations
    patience = settings.max_iterations if patience is None else patience

    def keep_going(it: Iterate):
        settled = (it.score <= 1.0) & (it.step <= settings.tol_step)
        stalled = it.iteration - it.since >= patience
        return ~settled & ~stalled & (it.iteration < limit)

    final = jax.lax.while_loop(keep_going, lambda it: am_iteration(data, problem, settings, ctx, it),
                               initial_iterate(data, problem, settings, ctx, start, rho_start))
    zeta = ctx.zeta_pinned + final.best_eta @ data.null.T
    score = jnp.max(final.best_residuals)
    return SolveResult(zeta=zeta, knots=_knots(data, ctx, final.best_eta), iterations=final.iteration,
                       converged=score <= 1.0, score=score, residuals=final.best_residuals)
