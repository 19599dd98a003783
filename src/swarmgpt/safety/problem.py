"""The per-drone horizon problem as constant matrices (numpy, built once per configuration).

Decision variables, per axis: the 11 Bernstein coefficients ζ of the reference position p_ref(τ)
over the horizon τ ∈ [0, T], T = (K − 1)·dt; the input at control instant i is
u_i = [p_ref(i·dt), ṗ_ref(i·dt)]. Continuity with the previous plan (p_ref and its first two
derivatives at τ = 0) is eliminated exactly: ζ = C⁺ c + N η with c the three pinned values and N
an orthonormal basis of the remaining 8 directions. The closed-loop model is condensed over the
horizon, so the predicted knot positions p_0 … p_K are affine in η:

    p = P_eta η + P_pin c + P_x0 x_0            (per axis)

Constraint rows (box, speed, acceleration/thrust, collision) are taken on the flown quintic
(:mod:`swarmgpt.safety.flown`) at knots i = 2 … K − 2 and, with ``subsamples`` > 1, at the
fractions j / subsamples of intervals i = 2 … K − 3: p_1 depends only on x_0 and the pinned input
(the trap in DESIGN §6: a start that already violates a limit would otherwise make every later
problem infeasible), and the last knots have no central difference. Each row is exact: the same
weights give the flown value there. Between rows the flown motion can still overshoot; the limits
are tightened by bounds derived from the interpolation itself (:func:`solver_settings`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import numpy as np
import scipy.optimize

from swarmgpt.config import GRAVITY, SwarmConfig
from swarmgpt.safety.bernstein import bernstein_matrix
from swarmgpt.safety.flown import (STENCIL_HALF_WIDTH, overshoot_bound, sample_fractions,
                                   segment_weights)
from swarmgpt.safety.model import condensed_positions, crazyflie_models

DEGREE = 10  # Bernstein degree of the reference per axis (11 coefficients)
N_PINNED = 3  # p_ref, ṗ_ref, p̈_ref continuous with the previous plan
FIRST_CONSTRAINED_KNOT = 2


def constrained_knots(horizon: int) -> tuple[int, int]:
    """First and one-past-last knot with constraint rows: every row needs the two knots on
    each side for its differences (see :mod:`swarmgpt.safety.flown`)."""
    return FIRST_CONSTRAINED_KNOT, horizon - STENCIL_HALF_WIDTH + 1


class RowGroup(NamedTuple):
    """Constraint rows at one fraction of the intervals r0 … r1 − 1: taps (3, 6) are the weights of
    knots i − 2 … i + 3 in the flown position, velocity and acceleration at t_i + fraction·dt."""

    fraction: float
    r0: int
    r1: int
    taps: np.ndarray


#: Intervals, from the first constrained one, that a plan commits: the next solve starts pinned
#: to this plan's reference (value, slope, curvature) one step ahead, so the model's lag leaves it
#: little say over the first of them, and a drone that keeps its previous plan flies into the
#: rest. A plan is only committed if these rows keep every limit. (With 2, a drone starved of
#: iterations kept its shifted plan into a speed breach of 1.83 m/s.)
COMMITTED_INTERVALS = 6
#: In-between samples are constrained on this many intervals from the first constrained one.
#: Every interval is flown only after it has passed through them (the plan moves one interval
#: per step), and by then its knots hardly change (the pinned input and the model's lag fix the
#: next few); beyond them the knots alone shape the plan, at a fraction of the cost.
SUBSAMPLED_INTERVALS = 16


def row_groups(horizon: int, dt: float, subsamples: int) -> tuple[RowGroup, ...]:
    """The constraint rows of a solve: knots 2 … K − 2 (fraction 0), then every other sample
    fraction of intervals 2 … 2 + SUBSAMPLED_INTERVALS − 1 (and ≤ K − 3: their six knots must lie
    in the horizon)."""
    first, last = constrained_knots(horizon)
    groups = []
    for fraction in sample_fractions(subsamples):
        taps = np.stack([segment_weights(np.array([fraction]), dt, d)[0] for d in range(3)])
        end = last if fraction == 0.0 else min(last - 1, first + SUBSAMPLED_INTERVALS)
        groups.append(RowGroup(float(fraction), first, end, taps))
    return tuple(groups)


@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """Static settings of the horizon solver (hashable: one compilation per settings value).

    Limits here are the *tightened* ones the solver enforces at the knots; the margins cover the
    flown motion between knots and the residual tolerance, so that the dense certificate passes.
    """

    horizon: int  # K, control steps per solve
    dt: float  # s
    max_iterations: int
    max_neighbours: int
    max_waypoints: int  # waypoint slots per solve (the nearest ones in the horizon)
    box_lo: tuple[float, float, float]  # m
    box_hi: tuple[float, float, float]  # m
    theta: tuple[float, float, float]  # inflated pairwise scale Θ′, m
    v_max: float  # m/s
    a_max: float  # m/s²
    thrust_min: float  # m/s², bound on ‖a + g e_z‖
    thrust_max: float  # m/s²
    neighbour_factor: float  # neighbours within this many Θ′ (scaled distance) are constrained
    subsamples: int = 2  # constrained samples per control interval (the knot and in between)
    # Cost weights (tracking per knot, smoothness of flown acceleration and reference acceleration).
    w_track: float = 1.0
    w_smooth: float = 1e-3
    w_input: float = 1e-3
    # Penalty weights of the waypoint and collision families (the limits': limit_penalty_weights).
    w_waypoint: float = 1.0
    #: Weight (per m², like the tracking weight per knot) of waypoints softened into the cost.
    w_soft_waypoint: float = 500.0
    w_collision: float = 1.0
    # Penalty schedule.
    rho_start: float = 1.0
    rho_growth: float = 1.25
    rho_max: float = 1e5
    #: Over-relaxation α of the projections and multiplier updates (Boyd et al. 2011, §3.4.3):
    #: they see α·(G ζ + c) + (1 − α)·h, not G ζ + c. bench/suite.py, iterations per solve
    #: summed over its 20 runs: α = 1: 599, 1.5: 503 (mean beat misses summed 0.392 / 0.350 m,
    #: every run as certified); 1.7 was worse (the 144-drone mirror: 127 against 74).
    relaxation: float = 1.5
    # Residual tolerances per family, in the family's units.
    tol_waypoint: float = 0.04  # m
    tol_box: float = 0.01  # m
    tol_speed: float = 0.02  # m/s
    tol_accel: float = 0.05  # m/s²
    tol_collision: float = 0.02  # scaled distance
    tol_step: float = 0.01  # m, largest knot change in the last iteration
    #: A fallback attempt stops when, with ρ at ``rho_max``, its residual score has not fallen
    #: below ``stall_progress`` of its last mark for ``stall_iterations`` iterations (the
    #: ``patience`` of :func:`swarmgpt.safety.solver.solve`). bench/suite.py, 20 runs, iterations
    #: per solve summed: 503 without, 463 with (every run as certified; the 144-drone mirror at
    #: 0.25 m 74 → 55). Solves as asked are not stopped: with a patience of 100 two crossings
    #: lost beats (8 on a circle at 0.25 m, 12 through one point at 0.15 m), with 200 the
    #: fallback share rose for little gain (the mirror: 50 iterations); a patience of 50 for
    #: every attempt let the 144-drone mirror collide.
    stall_iterations: int = 100
    stall_progress: float = 0.9
    #: Sideways share of the collision push (see projections.project_outside_unit_ball).
    swerve: float = 0.02


#: Acceleration and thrust keep this share of their range in reserve. Unlike the others this
#: margin is not derived: :func:`swarmgpt.safety.flown.overshoot_bound` says a knot sequence that
#: zig-zags at the sample rate could add far more, but the smoothness cost keeps the flown
#: acceleration close to its samples (bench/suite.py reports the overshoot measured).
ACCEL_MARGIN = 0.15
#: Constrained samples per interval are raised until the derived envelope inflation is at most
#: this (a bigger Θ′ spends the room that formations need).
MAX_THETA_INFLATION = 1.2
MAX_SUBSAMPLES = 4
#: Waypoint slots per solve. The reference already passes through every waypoint, so far ones
#: steer the plan through the tracking cost; the nearest ones are enforced.
MAX_WAYPOINT_SLOTS = 3


class DerivedMargins(NamedTuple):
    """Limits tightened by what the flown quintic can add between constrained samples.

    subsamples: constrained samples per interval. v_knot: speed bound at the samples, m/s.
    box_margin: m. theta_inflation: Θ′ = theta_inflation · Θ. speed_overshoot,
    position_overshoot: the interpolation bounds they come from (m/s, m).
    """

    subsamples: int
    v_knot: float
    box_margin: float
    theta_inflation: float
    speed_overshoot: float
    position_overshoot: float


@functools.lru_cache(maxsize=64)
def derived_margins(dt: float, v_max: float, a_sample: float, theta_min: float, tol_speed: float,
                    tol_accel: float, tol_box: float, tol_collision: float) -> DerivedMargins:
    """Tighten speed, room and separation so that the dense flown motion keeps the true limits.

    With samples h = dt / n apart (converged solves keep each sample within its tolerance):

    - speed: ‖v(t)‖ ≤ max of the two sample speeds + R_v, so samples keep v_max − tol − R_v;
    - room: each coordinate overshoots its samples by at most R_p, so the box shrinks by tol + R_p;
    - separation of a pair, scaled by Θ (smallest axis θ_min): along the chord between two
      samples outside radius ρ the scaled distance is ≥ √(ρ² − (c/2)²) with c ≤ h·2 v_max/θ_min
      (both drones within v_max), and the curve leaves the chord by ≤ 2 R_p/θ_min, so
      ρ = ι(1 − tol) with ι = √((1 + 2R_p/θ_min)² + (h v_max/θ_min)²) / (1 − tol) keeps ≥ 1.

    R_v, R_p are :func:`swarmgpt.safety.flown.overshoot_bound` at the sample bounds. n is the
    smallest number of samples (2 … MAX_SUBSAMPLES) with ι ≤ MAX_THETA_INFLATION.
    """
    for n in range(2, MAX_SUBSAMPLES + 1):
        # The bound grows with the speed it is given, so one step from the top is safe.
        speed_overshoot = overshoot_bound(1, dt, n, v_max, a_sample + tol_accel)
        v_knot = v_max - tol_speed - speed_overshoot
        position_overshoot = overshoot_bound(0, dt, n, v_knot + tol_speed, a_sample + tol_accel)
        h = dt / n
        inflation = math.hypot(1 + 2 * position_overshoot / theta_min, h * v_max / theta_min) / (1 - tol_collision)
        if inflation <= MAX_THETA_INFLATION or n == MAX_SUBSAMPLES:
            return DerivedMargins(n, v_knot, tol_box + position_overshoot, inflation, speed_overshoot,
                                  position_overshoot)
    raise AssertionError("unreachable")


def _box_floor(config: SwarmConfig, margin: float) -> tuple[float, float, float]:
    """The box's lower corner: the arena's less the margin, except that the floor admits the
    ground spots (a drone stands there before take-off and after landing)."""
    lo = [float(v) + margin for v in config.arena.min]
    lo[2] = min(lo[2], float(config.ground[:, 2].min()))
    return tuple(lo)  # type: ignore[return-value]


def solver_settings(config: SwarmConfig) -> SolverSettings:
    """Tightened limits and solver settings for ``config``."""
    f = config.filter
    lim = config.limits
    dt = 1.0 / float(f.rate_hz)
    defaults = SolverSettings
    a_max = lim.a_max * (1 - ACCEL_MARGIN)
    margins = derived_margins(dt, float(lim.v_max), float(a_max), float(np.min(config.theta)),
                              defaults.tol_speed, defaults.tol_accel, defaults.tol_box,
                              defaults.tol_collision)
    theta = tuple(float(v) * margins.theta_inflation for v in config.theta)
    return SolverSettings(
        horizon=int(f.horizon), dt=dt, max_iterations=int(f.max_iterations),
        max_neighbours=int(f.max_neighbours), max_waypoints=MAX_WAYPOINT_SLOTS,
        box_lo=_box_floor(config, margins.box_margin),
        box_hi=tuple(float(v) - margins.box_margin for v in config.arena.max),
        theta=theta,  # type: ignore[arg-type]
        v_max=margins.v_knot,
        a_max=a_max,
        thrust_min=lim.thrust_min + ACCEL_MARGIN * (GRAVITY - lim.thrust_min),
        thrust_max=lim.thrust_max - ACCEL_MARGIN * (lim.thrust_max - GRAVITY),
        neighbour_factor=float(f.neighbour_factor),
        subsamples=margins.subsamples,
    )


#: Speed and acceleration residuals are penalised as the distance they make over this time, s
#: (the penalty weighs speed rows τ² and acceleration rows τ⁴ against the room's metres). Tuned on
#: bench/suite.py at 8 Hz, iterations per solve summed over 20 scene runs: τ = dt (every family in
#: metres per control step, the weights before) 843; 2 dt 735; 0.354 s ≈ 2.8 dt 645; 3.5 dt 707;
#: a residual at its tolerance costing the same in every family (≈ 4 dt) 678. Mean beat miss
#: 0.0207 m at dt and at 0.354 s; certified runs the same (19 of 20).
LIMIT_PENALTY_TIME_S = 0.354


def limit_penalty_weights() -> tuple[float, float, float]:
    """Penalty weights of the room, speed and acceleration rows (the thrust rows share the
    acceleration's), per unit of ρ: 1, τ², τ⁴ with τ = LIMIT_PENALTY_TIME_S.

    With τ = dt the speed and acceleration penalties were too weak against the soft pull of a
    fallback: a drone whose beat was out of reach spent ~450 iterations there with its speed
    residual 10–150 times its tolerance while ρ sat at its cap (spin200: 97.7 iterations per solve,
    52.4 with τ = 0.354 s).
    """
    tau = LIMIT_PENALTY_TIME_S
    return 1.0, tau**2, tau**4


class HorizonData(NamedTuple):
    """Constant matrices of the horizon problem. Leading axis 3 = (x, y, z); n = 8 free
    directions; K = horizon.

    P_eta (3, K+1, n), P_pin (3, K+1, 3), P_x0 (3, K+1, 2): knot positions as affine map.
    null (11, n), pin_inverse (11, 3): ζ = pin_inverse c + null η.
    hessian (3, n, n): the cost Hessian of each axis (tracking and smoothness).
    S_fixed (3, n, n): Σ w_f G_fᵀG_f of the box, speed, acceleration and thrust families (weights
        of :func:`limit_penalty_weights`).
    S_pos (3, n, n): G_posᵀG_pos (one collision constraint, before the 1/Θ′² scale).
    input_smooth (3, n, 3): w_input·(W₂N)ᵀ(W₂ C⁺) — the pinned part of the reference-smoothness gradient.
    rows_pos, rows_vel, rows_acc (R, K+1): the flown position, velocity and acceleration at the
        R constraint rows (:func:`family_operators`); rows_smooth (R₀, K+1): acceleration at the
        constrained knots (the smoothness cost).
    G_pos, G_vel, G_acc (3, R, n): the same rows as maps from η (rows_* @ P_eta per axis).
    committed_pos, committed_vel, committed_acc (Rc, K+1): the rows of rows_pos, rows_vel,
        rows_acc in the first COMMITTED_INTERVALS intervals.
    shift (11, 11): coefficients of τ ↦ p_ref(τ + dt) (the warm start).
    pin_next (3, 11): p_ref, ṗ_ref, p̈_ref at τ = dt (the next step's pinned values).
    models_A (3, 2, 2), models_B (3, 2, 2): per-axis closed-loop model.
    ref_rows (3, K, 11): p_ref, ṗ_ref, p̈_ref at the control instants 0 … K − 1 (the inputs a plan
        sends, and the backup plan's reference triples, :mod:`swarmgpt.safety.backup`).
    P_inputs (3, K+1, 2K): knot positions as a map from the stacked inputs u_0 … u_{K−1}
        (each [p_ref, ṗ_ref]), per axis; with P_x0 the knots of any reference sequence.
    fit_eta (n, K): η of the plan whose reference positions at the instants are nearest (least
        squares) to given ones, with the pinned part taken off first.
    reach_bounded (), bool: the speed rows determine η, so the maps below bound the reach (a
        horizon too short for that has zeros there and no bound).
    reach_speed (3, K+1, R), reach_offset (3, K+1, K+1): every knot position as a function of the
        speed rows, per axis: p_k(η) = reach_offset[k] · p(0) + reach_speed[k] · v(η), with p(0)
        the knots at η = 0 and v(η) = rows_vel · p(η) (see :func:`speed_row_representation`).
    """

    P_eta: np.ndarray
    P_pin: np.ndarray
    P_x0: np.ndarray
    null: np.ndarray
    pin_inverse: np.ndarray
    hessian: np.ndarray
    S_fixed: np.ndarray
    S_pos: np.ndarray
    input_smooth: np.ndarray
    rows_pos: np.ndarray
    rows_vel: np.ndarray
    rows_acc: np.ndarray
    rows_smooth: np.ndarray
    G_pos: np.ndarray
    G_vel: np.ndarray
    G_acc: np.ndarray
    committed_pos: np.ndarray
    committed_vel: np.ndarray
    committed_acc: np.ndarray
    shift: np.ndarray
    pin_next: np.ndarray
    models_A: np.ndarray
    models_B: np.ndarray
    ref_rows: np.ndarray
    P_inputs: np.ndarray
    fit_eta: np.ndarray
    reach_bounded: np.ndarray
    reach_speed: np.ndarray
    reach_offset: np.ndarray


def speed_row_representation(P_eta: np.ndarray, rows_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Knot positions of one axis written through its speed rows, for the reach bound.

    The speed rows G = rows_vel · P_eta (R, n) have full column rank, so the η-part of every
    step between knots, P_eta[k+1] − P_eta[k], is exactly a combination d_k · G of them; each
    d_k is the one of least ‖d_k‖₁ (a small linear programme: it puts its weight on the speed
    rows of that step, about dt in all). With c_k = d_0 + … + d_{k−1}, for every η

        p_k(η) = p_k(0) + c_k · (v(η) − v(0)),

    so a plan whose speed rows keep ‖v‖ ≤ v̄ puts a waypoint w · p (or the way w · p between
    two waypoints) inside w · (p(0) − C v(0)) ± v̄ ‖w C‖₁ on this axis, about v̄ times the time
    it has: a sound necessary condition for reaching it
    (:func:`swarmgpt.safety.solver.waypoints_out_of_reach`).

    Args:
        P_eta: knot positions as a map from η, shape (K+1, n).
        rows_vel: flown velocity at the constraint rows, shape (R, K+1).

    Returns:
        C (K+1, R) and the offset map I − C · rows_vel (K+1, K+1), or None when the speed rows
        do not determine η (a short horizon has fewer rows than directions): then nothing bounds
        the reach.

    Raises:
        AssertionError: the programme failed.
    """
    G = rows_vel @ P_eta
    G_inverse = np.linalg.pinv(G)
    scale = max(1.0, float(np.abs(P_eta).max()))
    if not np.allclose(G_inverse @ G, np.eye(G.shape[1]), atol=1e-9):
        return None
    R = G.shape[0]
    steps = []
    for delta in np.diff(P_eta, axis=0):
        # d = d⁺ − d⁻ with d⁺, d⁻ ≥ 0: minimise Σ d⁺ + d⁻ subject to d G = delta.
        lp = scipy.optimize.linprog(np.ones(2 * R), A_eq=np.hstack([G.T, -G.T]), b_eq=delta,
                                    bounds=(0, None), method="highs")
        if lp.status != 0:
            raise AssertionError(f"reach bound: {lp.message}")
        d = lp.x[:R] - lp.x[R:]
        # The programme meets the equality to its own tolerance; the bound needs it exactly.
        steps.append(d + (delta - d @ G) @ G_inverse)
    C = np.concatenate([np.zeros((1, R)), np.cumsum(steps, axis=0)])
    if not np.allclose(C @ G, P_eta - P_eta[0], atol=1e-12 * scale):
        raise AssertionError("reach bound: the representation is not exact")
    return C, np.eye(P_eta.shape[0]) - C @ rows_vel


@functools.lru_cache(maxsize=32)
def _speed_row_representation_of(P_eta: bytes, rows_vel: bytes, n_knots: int) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`speed_row_representation` of arrays given as float64 bytes, made once per horizon
    and axis model (its linear programmes take ~0.1 s)."""
    return speed_row_representation(np.frombuffer(P_eta).reshape(n_knots, -1),
                                    np.frombuffer(rows_vel).reshape(-1, n_knots))


def family_operators(horizon: int, dt: float, subsamples: int = 1) -> dict[str, np.ndarray]:
    """Explicit knot-space matrices of the constraint and cost rows, shape (rows, K + 1).

    ``position``/``velocity``/``acceleration`` rows are the constraint rows of :func:`row_groups`
    (knots first, then each in-between fraction), ``interval`` (rows,) the interval each lies
    in; ``smooth`` rows are the flown acceleration at the constrained knots (the smoothness
    cost); ``track`` rows are knots 1 … K. The solver
    applies the same operators by slicing; these are for building the constant matrices and for
    tests.
    """
    n_knots = horizon + 1
    blocks: dict[str, list[np.ndarray]] = {"position": [], "velocity": [], "acceleration": []}
    for group in row_groups(horizon, dt, subsamples):
        rows = np.arange(group.r0, group.r1)
        for name, taps in zip(blocks, group.taps):
            block = np.zeros((rows.size, n_knots))
            for offset, weight in enumerate(taps, start=-STENCIL_HALF_WIDTH):
                if weight != 0.0:
                    block[np.arange(rows.size), rows + offset] = weight
            blocks[name].append(block)
    ops = {name: np.concatenate(parts) for name, parts in blocks.items()}
    ops["smooth"] = blocks["acceleration"][0]
    ops["track"] = np.eye(n_knots)[1:]
    ops["interval"] = np.concatenate([np.arange(g.r0, g.r1) for g in row_groups(horizon, dt, subsamples)])
    return ops


def build_horizon(settings: SolverSettings) -> HorizonData:
    """Assemble the constant matrices for ``settings`` (pure numpy, ~1 ms)."""
    K, dt = settings.horizon, settings.dt
    duration = (K - 1) * dt
    tau = np.arange(K) * dt
    W0 = bernstein_matrix(DEGREE, tau, duration, 0)
    W1 = bernstein_matrix(DEGREE, tau, duration, 1)
    W2 = bernstein_matrix(DEGREE, tau, duration, 2)
    # u_i = [W0_i ζ; W1_i ζ], interleaved to match condensed_positions' input stacking.
    inputs_of_zeta = np.empty((2 * K, DEGREE + 1))
    inputs_of_zeta[0::2], inputs_of_zeta[1::2] = W0, W1

    pinned_rows = np.stack([bernstein_matrix(DEGREE, np.zeros(1), duration, d)[0] for d in range(N_PINNED)])
    pin_inverse = np.linalg.pinv(pinned_rows)
    _, _, vt = np.linalg.svd(pinned_rows)
    null = vt[N_PINNED:].T  # (11, 8), orthonormal, pinned_rows @ null = 0

    ops = family_operators(K, dt, settings.subsamples)
    models = crazyflie_models(1.0 / dt)
    w_box, w_speed, w_accel = limit_penalty_weights()
    P_eta, P_pin, P_x0, P_inputs, hessians, S_fixed, S_pos, input_smooth = [], [], [], [], [], [], [], []
    for model in models:
        Sx, Su = condensed_positions(model, K)
        Pz = Su @ inputs_of_zeta
        P_inputs.append(Su)
        Pe = Pz @ null
        P_eta.append(Pe)
        P_pin.append(Pz @ pin_inverse)
        P_x0.append(Sx)
        Gt, Gs = ops["track"] @ Pe, ops["smooth"] @ Pe
        Gi = W2 @ null
        hessian = (settings.w_track * Gt.T @ Gt + settings.w_smooth * Gs.T @ Gs
                   + settings.w_input * Gi.T @ Gi)
        hessians.append(hessian)
        Gp, Gv, Ga = ops["position"] @ Pe, ops["velocity"] @ Pe, ops["acceleration"] @ Pe
        # Acceleration rows appear in two families (the a_max ball and the thrust annulus).
        S_fixed.append(w_box * Gp.T @ Gp + w_speed * Gv.T @ Gv + 2.0 * w_accel * Ga.T @ Ga)
        S_pos.append(Gp.T @ Gp)
        input_smooth.append(settings.w_input * Gi.T @ (W2 @ pin_inverse))

    committed = ops["interval"] < FIRST_CONSTRAINED_KNOT + COMMITTED_INTERVALS
    fit_times = np.linspace(0.0, duration, DEGREE + 1)
    basis = bernstein_matrix(DEGREE, fit_times, duration, 0)
    shift = np.linalg.solve(basis, bernstein_matrix(DEGREE, fit_times + dt, duration, 0))
    pin_next = np.stack([bernstein_matrix(DEGREE, np.array([dt]), duration, d)[0] for d in range(N_PINNED)])
    reach = [_speed_row_representation_of(np.ascontiguousarray(P, dtype=float).tobytes(),
                                          np.ascontiguousarray(ops["velocity"], dtype=float).tobytes(), K + 1)
             for P in P_eta]
    return HorizonData(
        P_eta=np.stack(P_eta), P_pin=np.stack(P_pin), P_x0=np.stack(P_x0), null=null,
        pin_inverse=pin_inverse, hessian=np.stack(hessians), S_fixed=np.stack(S_fixed),
        S_pos=np.stack(S_pos), input_smooth=np.stack(input_smooth),
        rows_pos=ops["position"], rows_vel=ops["velocity"], rows_acc=ops["acceleration"],
        rows_smooth=ops["smooth"], G_pos=np.stack([ops["position"] @ P for P in P_eta]),
        G_vel=np.stack([ops["velocity"] @ P for P in P_eta]),
        G_acc=np.stack([ops["acceleration"] @ P for P in P_eta]),
        committed_pos=ops["position"][committed], committed_vel=ops["velocity"][committed],
        committed_acc=ops["acceleration"][committed],
        shift=shift, pin_next=pin_next,
        models_A=np.stack([m.A for m in models]), models_B=np.stack([m.B for m in models]),
        ref_rows=np.stack([W0, W1, W2]), P_inputs=np.stack(P_inputs), fit_eta=np.linalg.pinv(W0 @ null),
        reach_bounded=np.asarray(all(r is not None for r in reach)),
        reach_speed=np.stack([np.zeros((K + 1, ops["velocity"].shape[0])) if r is None else r[0] for r in reach]),
        reach_offset=np.stack([np.zeros((K + 1, K + 1)) if r is None else r[1] for r in reach]),
    )
