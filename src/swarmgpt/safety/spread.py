"""Crossings spread out before the filter: one plan for the whole swarm at its crowded moments.

The filter (:mod:`swarmgpt.safety.filter`) solves each drone against its neighbours' predictions.
Where the reference sends many drones through one place at once (a mirrored grid: every drone of
a row meets every other at the row's centre, at the same instant), those local solves find their
way around each other only slowly: fallbacks, drones holding in the crowd, late beats, and most of
the filter's iterations. Such a reference is fixed here, for all drones together, before any
solve: each drone gets a smooth offset from its reference, zero at its enforced beats, that keeps
every pair ``MARGIN`` envelopes apart where the reference let them touch, within the speed limit
and the room, and as small as that allows.

The offsets are a cubic spline per drone (a control point every ``KNOT_SPACING`` control steps)
times a weight that is 0 at the drone's enforced waypoints and rises smoothly over ``RAMP_S`` (so
offsets have no kink at a beat), and are found by Adam steps on a penalty: overlap of every near
pair at every step where it is near (its cost grows with the crowding, not with the show's
length), speed over the limit, leaving the room (only where the reference itself keeps them), the
offsets' acceleration and their size. The near pairs are found again every ``REFRESH_EVERY`` steps.

This plan is only the filter's new reference: the filter still makes the flown show safe, and the
certificate still judges it against the design (its beats are untouched). A reference whose drones
never touch each other's envelope where they are free to move is returned as it is.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

#: Scaled distance (1: envelopes touching) the plan keeps between drones where it can.
MARGIN = 1.25
#: Time over which a drone's offset may grow from 0 at a beat, s.
RAMP_S = 1.0
#: Control steps between the offsets' spline control points.
KNOT_SPACING = 4
ITERATIONS = 300
REFRESH_EVERY = 50
#: Adam's step on the control points, m.
STEP_M = 0.02
#: Pairs are near when they come within MARGIN + NEAR_SLACK (scaled) of each other: offsets move
#: a drone by less than that between two searches.
NEAR_SLACK = 1.5
#: Penalty weights: overlap and limits (per squared scaled distance, m/s, m), then the offsets'
#: acceleration ((m/s²)²) and size (m²).
_W_OVERLAP, _W_LIMIT, _W_ACCEL, _W_SIZE = 100.0, 1e4, 1e-3, 1e-2
_ADAM_B1, _ADAM_B2 = 0.9, 0.999


class Spread(NamedTuple):
    """pos: the new reference, (N, S, 3), m. offset_m: each drone's largest offset from its
    reference, (N,), m. before, after: the least scaled distance between drones at their free
    samples (weight > 0), in the reference and in the new one."""

    pos: np.ndarray
    offset_m: np.ndarray
    before: float
    after: float


def free_weights(n_samples: int, dt: float, waypoint_times: np.ndarray, waypoint_mask: np.ndarray,
                 window: tuple[float, float] | None = None) -> np.ndarray:
    """How free each drone is to leave its reference at each control step, shape (N, S), in [0, 1].

    0 at the first and last step, at each drone's enforced waypoints (``waypoint_times`` (W,) s
    from the first step, ``waypoint_mask`` (N, W)) and outside ``window`` (s, e.g. the airborne
    part of a ground-to-ground show); it rises as a smoothstep over ``RAMP_S`` away from them.
    """
    t = np.arange(n_samples) * dt
    edges = [0.0, t[-1], *(window or ())]
    weights = np.empty((waypoint_mask.shape[0], n_samples))
    for n in range(waypoint_mask.shape[0]):
        pins = np.concatenate([edges, np.asarray(waypoint_times)[waypoint_mask[n]]])
        s = np.clip(np.min(np.abs(t[:, None] - pins[None, :]), axis=1) / RAMP_S, 0.0, 1.0)
        weights[n] = s * s * (3 - 2 * s)
    if window is not None:
        weights[:, (t < window[0]) | (t > window[1])] = 0.0
    return weights


def spline_weights(every: int) -> np.ndarray:
    """Uniform cubic B-spline with a control point every ``every`` steps: step q·every + r lies
    on control points q … q + 3 with the weights of row r, shape (every, 4), each row summing to 1."""
    u = np.arange(every) / every
    return np.stack([(1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1, u**3], axis=1) / 6


def n_control_points(n_samples: int, every: int) -> int:
    """C: enough control points for ``n_samples`` steps (:func:`spline_weights`)."""
    return -(-n_samples // every) + 3


def near_contacts(pos: np.ndarray, theta: np.ndarray, radius: float, weights: np.ndarray) -> np.ndarray:
    """Every (i, j, step) with i < j within scaled distance ``radius`` of each other at that step
    while one of them is free to move (``weights`` (N, S) > 0), shape (E, 3), from ``pos`` (N, S, 3)
    and the pairwise scale ``theta`` (3,)."""
    scaled = pos / np.asarray(theta)
    found = []
    for step in range(pos.shape[1]):
        pairs = cKDTree(scaled[:, step]).query_pairs(radius, output_type="ndarray")
        pairs = pairs[(weights[pairs[:, 0], step] > 0) | (weights[pairs[:, 1], step] > 0)]
        found.append(np.column_stack([np.sort(pairs, axis=1), np.full(len(pairs), step)]))
    return np.concatenate(found).astype(int) if found else np.zeros((0, 3), dtype=int)


def least_scaled_distance(pos: np.ndarray, theta: np.ndarray, contacts: np.ndarray) -> float:
    """The least scaled distance over ``contacts`` (E, 3) (inf where there are none)."""
    if not len(contacts):
        return float("inf")
    i, j, step = contacts.T
    return float(np.min(np.linalg.norm((pos[i, step] - pos[j, step]) / np.asarray(theta), axis=-1)))


class _Problem(NamedTuple):
    """The fixed inputs of the penalty (arrays only, so that it is one jit per shape)."""

    ref: jax.Array  # (N, S, 3)
    weights: jax.Array  # (N, S)
    spline: jax.Array  # (KNOT_SPACING, 4), spline_weights
    inv_theta: jax.Array  # (3,)
    speed_cap: jax.Array  # (N, S − 1), m/s
    lo_cap: jax.Array  # (N, S, 3), m
    hi_cap: jax.Array  # (N, S, 3), m
    dt: jax.Array


def _offsets(points: jax.Array, problem: _Problem) -> jax.Array:
    """The offsets (N, S, 3) of the control points ``points`` (N, C, 3)."""
    n, n_points, _ = points.shape
    blocks = n_points - 3
    # Static slices, not a gather: its gradient (a scatter) took seconds to compile.
    window = jnp.stack([points[:, k:k + blocks] for k in range(4)], axis=2)  # (N, Q, 4, 3)
    curve = jnp.einsum("rk,nqka->nqra", problem.spline, window).reshape(n, -1, 3)
    return problem.weights[:, :, None] * curve[:, :problem.weights.shape[1]]


#: The offsets of the control points outside the Adam loop (one kernel, not op by op).
_offsets_of = jax.jit(_offsets)


def _length(v: jax.Array) -> jax.Array:
    """‖v‖ over the last axis, with a finite gradient at 0 (drones on top of each other, or still)."""
    return jnp.sqrt(jnp.sum(v * v, axis=-1) + 1e-12)


def _penalty(points: jax.Array, contacts: jax.Array, contact_mask: jax.Array, problem: _Problem) -> jax.Array:
    offsets = _offsets(points, problem)
    pos = problem.ref + offsets
    i, j, step = contacts[:, 0], contacts[:, 1], contacts[:, 2]
    distance = _length((pos[i, step] - pos[j, step]) * problem.inv_theta)
    overlap = jnp.sum(jnp.maximum(MARGIN - distance, 0.0) ** 2 * contact_mask)
    speed = _length(jnp.diff(pos, axis=1)) / problem.dt
    over_speed = jnp.sum(jnp.maximum(speed - problem.speed_cap, 0.0) ** 2)
    outside = jnp.sum(jnp.maximum(problem.lo_cap - pos, 0.0) ** 2 + jnp.maximum(pos - problem.hi_cap, 0.0) ** 2)
    accel = (offsets[:, 2:] - 2 * offsets[:, 1:-1] + offsets[:, :-2]) / problem.dt**2
    return (_W_OVERLAP * overlap + _W_LIMIT * (over_speed + outside)
            + _W_ACCEL * jnp.sum(accel * accel) + _W_SIZE * jnp.sum(offsets * offsets))


@jax.jit
def _adam_steps(points, moments, first_step, contacts, contact_mask, problem: _Problem):
    """``REFRESH_EVERY`` Adam steps on the control points (N, C, 3) from ``moments`` (two arrays
    like ``points``) at step count ``first_step``."""
    gradient = jax.grad(_penalty)

    def step(k, carry):
        points, (m, v) = carry
        g = gradient(points, contacts, contact_mask, problem)
        m = _ADAM_B1 * m + (1 - _ADAM_B1) * g
        v = _ADAM_B2 * v + (1 - _ADAM_B2) * g * g
        count = first_step + k + 1
        update = (m / (1 - _ADAM_B1**count)) / (jnp.sqrt(v / (1 - _ADAM_B2**count)) + 1e-12)
        return points - STEP_M * update, (m, v)

    return jax.lax.fori_loop(0, REFRESH_EVERY, step, (points, moments))


def _padded(contacts: np.ndarray, capacity: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``contacts`` padded to ``capacity`` or, where they need more, the next power of two (the
    near pairs thin out as the drones spread: one compiled shape per show), with its mask."""
    if len(contacts) > capacity:
        capacity = 1 << max(int(len(contacts) - 1).bit_length(), 4)
    out = np.zeros((capacity, 3), dtype=int)
    out[:len(contacts)] = contacts
    return out, np.arange(capacity) < len(contacts)


def spread_crossings(ref_pos: np.ndarray, dt: float, waypoint_times: np.ndarray, waypoint_mask: np.ndarray,
                     theta: np.ndarray, v_max: float, box_lo: np.ndarray, box_hi: np.ndarray,
                     window: tuple[float, float] | None = None, seed: int = 0) -> Spread:
    """Offsets that keep the drones apart where the reference crowds them (see the module).

    Args:
        ref_pos: the reference at the control steps, shape (N, S, 3), m.
        dt: the control step, s.
        waypoint_times: shape (W,), s from the first step; waypoint_mask: enforced, (N, W).
        theta: the pairwise envelope Θ (two drones touch at scaled distance 1), (3,), m.
        v_max: the speed the new reference keeps where the reference does, m/s.
        box_lo, box_hi: the room it keeps where the reference does, (3,), m.
        window: where the drones may move at all (s from the first step); None: everywhere.
        seed: for the small random start that tells apart drones exactly on top of each other.
    """
    ref_pos = np.asarray(ref_pos, dtype=float)
    theta = np.asarray(theta, dtype=float)
    n, n_samples, _ = ref_pos.shape
    weights = free_weights(n_samples, dt, waypoint_times, waypoint_mask, window)
    touching = near_contacts(ref_pos, theta, 1.0, weights)
    before = least_scaled_distance(ref_pos, theta, touching)
    if before >= 1.0:
        return Spread(ref_pos, np.zeros(n), before, before)

    speed = np.linalg.norm(np.diff(ref_pos, axis=1), axis=-1) / dt
    problem = _Problem(
        ref=jnp.asarray(ref_pos), weights=jnp.asarray(weights), spline=jnp.asarray(spline_weights(KNOT_SPACING)),
        inv_theta=jnp.asarray(1.0 / theta), speed_cap=jnp.asarray(np.maximum(speed, v_max)),
        lo_cap=jnp.asarray(np.minimum(ref_pos, box_lo)), hi_cap=jnp.asarray(np.maximum(ref_pos, box_hi)),
        dt=jnp.asarray(dt))
    # Only the drones of touching pairs start off their reference; the rest move only if pushed.
    moving = np.zeros(n, dtype=bool)
    moving[touching[:, :2].ravel()] = True
    rng = np.random.default_rng(seed)
    start = rng.normal(scale=STEP_M, size=(n, n_control_points(n_samples, KNOT_SPACING), 3)) * moving[:, None, None]
    points = jnp.asarray(start)
    moments = (jnp.zeros_like(points), jnp.zeros_like(points))
    capacity = 0
    for first in range(0, ITERATIONS, REFRESH_EVERY):
        pos = ref_pos + np.asarray(_offsets_of(points, problem))
        near, mask = _padded(near_contacts(pos, theta, MARGIN + NEAR_SLACK, weights), capacity)
        capacity = len(mask)
        points, moments = _adam_steps(points, moments, first, jnp.asarray(near), jnp.asarray(mask), problem)

    pos = ref_pos + np.asarray(_offsets_of(points, problem))
    if not np.all(np.isfinite(pos)):
        return Spread(ref_pos, np.zeros(n), before, before)
    after = least_scaled_distance(pos, theta, near_contacts(pos, theta, MARGIN, weights))
    if after <= before:
        return Spread(ref_pos, np.zeros(n), before, before)
    return Spread(pos, np.max(np.linalg.norm(pos - ref_pos, axis=-1), axis=1), before, after)
