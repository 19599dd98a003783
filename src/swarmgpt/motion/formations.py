"""Formations: target shapes, optimal assignment of drones to targets, and the transition.

A formation planner builds the shape's points for the group's size (heights absolute, centred on
x = y = 0), centres it over the group's centroid (moved inward just enough to fit the arena; a
formation without a size of its own is drawn tighter when it does not fit at the configured
spacing, never closer than the clearance an action's end needs), checks that it fits the arena
and keeps every pair of drones outside each other's envelope (otherwise
:class:`PrimitiveFailure` with the numbers: a formation is never squeezed), assigns
drones to points with the Hungarian method on squared distances, and flies each drone to its
point along a minimum-jerk straight line over the action.

Planners share the signature of :mod:`swarmgpt.motion.motions`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
from scipy.optimize import brentq, linear_sum_assignment

from swarmgpt.config import SwarmConfig
from swarmgpt.motion.clearance import leaves_room
from swarmgpt.motion.path import Path, PrimitiveFailure, straight_path

#: Gaps this much smaller than the envelope are rounding, not a violation.
TOLERANCE = 1e-9
#: Tries at drawing a formation small enough for the room (sizes are nearly linear in the spacing).
FIT_ATTEMPTS = 4
STAR_POINTS = 5


def assign(start: np.ndarray, targets: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
    """Optimal assignment of drones to target points, minimising Σ‖Θ⁻¹(start_i − target_σ(i))‖².

    Measured in the envelope-scaled space (Θ = 2·radii per axis), where every drone's envelope
    is the same ball, the minimum-sum-of-squares assignment flown along straight lines with one
    time law (what a formation does) keeps every pair at least as far apart as start and goal
    permit, when both are spread by √2 or more (Turpin, Michael, Kumar: CAPT, 2014); plain
    Euclidean distances give no such guarantee for a taller-than-wide envelope.

    Args:
        start: drone positions, shape (n, 3), m.
        targets: points, shape (n, 3), m.
        theta: Θ per axis, shape (3,), m; None measures in metres.

    Returns:
        the target of each drone, shape (n, 3), m (a permutation of ``targets``).
    """
    return targets[assignment(start, targets, theta)]


def assignment(start: np.ndarray, targets: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
    """The index of each drone's target in :func:`assign`'s optimal assignment, shape (n,)."""
    scale = np.ones(3) if theta is None else np.asarray(theta, dtype=float)
    cost = (((start[:, None, :] - targets[None, :, :]) / scale) ** 2).sum(axis=-1)
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(start.shape[0], dtype=int)
    out[rows] = cols
    return out


def closest_pair(points: np.ndarray, theta: np.ndarray) -> tuple[int, int, float]:
    """The pair of points with the smallest envelope-scaled distance ‖(p_i − p_j)/Θ‖.

    Args:
        points: shape (n, 3), m, n ≥ 2.
        theta: Θ per axis, shape (3,), m.

    Returns:
        (i, j, scaled distance) with i < j.
    """
    scaled = (points[:, None, :] - points[None, :, :]) / theta
    dist = np.linalg.norm(scaled, axis=-1)
    np.fill_diagonal(dist, np.inf)
    i, j = np.unravel_index(np.argmin(dist), dist.shape)
    return int(min(i, j)), int(max(i, j)), float(dist[i, j])


def _spacing(params, config: SwarmConfig) -> float:
    return params.get("spacing_m") or config.spacing


def circle_points(n: int, radius: float, height: float) -> np.ndarray:
    """``n`` points evenly on a horizontal circle of ``radius`` m at ``height`` m, shape (n, 3)."""
    angle = 2 * math.pi * np.arange(n) / n
    return np.stack([radius * np.cos(angle), radius * np.sin(angle), np.full(n, height)], axis=1)


def circle_radius(n: int, spacing: float) -> float:
    """Radius at which ``n`` points on a circle are ``spacing`` m apart (chord), m."""
    return 0.0 if n < 2 else spacing / (2 * math.sin(math.pi / n))


def shape_circle(n, params, config) -> np.ndarray:
    radius = params["radius_m"] or circle_radius(n, config.spacing)
    return circle_points(n, radius, params["height_m"])


def _outline_points(corners: np.ndarray, n: int) -> np.ndarray:
    """``n`` points at equal arc length along the closed polygon ``corners`` (shape (m, 2)),
    starting at the first corner. Returns shape (n, 2)."""
    edges = np.roll(corners, -1, axis=0) - corners
    lengths = np.linalg.norm(edges, axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    where = np.arange(n) * cumulative[-1] / n
    edge = np.clip(np.searchsorted(cumulative, where, side="right") - 1, 0, len(corners) - 1)
    fraction = (where - cumulative[edge]) / lengths[edge]
    return corners[edge] + fraction[:, None] * edges[edge]


def star_corners(inner: float, step: float) -> np.ndarray:
    """Corners of a five-pointed star, tips first, shape (10, 2), m: tips at ``inner + step``,
    notches at ``inner``."""
    angle = math.pi / 2 + math.pi * np.arange(2 * STAR_POINTS) / STAR_POINTS
    radius = np.where(np.arange(2 * STAR_POINTS) % 2 == 0, inner + step, inner)
    return np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=1)


def _star_perimeter(inner: float, step: float) -> float:
    outer = inner + step
    edge = math.sqrt(inner ** 2 + outer ** 2 - 2 * inner * outer * math.cos(math.pi / STAR_POINTS))
    return 2 * STAR_POINTS * edge


def shape_star(n, params, config) -> np.ndarray:
    """Drones evenly along the outline of a star whose tips stand ``radius_step_m`` beyond its
    notches; the notch radius grows with the swarm so that drones are ``spacing_m`` apart along
    the outline (more for small swarms, whose notches must still be a spacing apart)."""
    spacing, step = _spacing(params, config), params["radius_step_m"]
    needed = n * spacing
    # The five notches themselves must stay a spacing apart.
    smallest = spacing / (2 * math.sin(math.pi / STAR_POINTS))
    inner = smallest if _star_perimeter(smallest, step) >= needed else brentq(
        lambda r: _star_perimeter(r, step) - needed, smallest, needed)
    xy = _outline_points(star_corners(inner, step), n)
    return np.column_stack([xy, np.full(n, params["height_m"])])


def ring_sizes(n: int) -> list[int]:
    """How many drones each ring of a cone holds, from the apex: 1, then rings k = 1, 2, ...
    of radius k·spacing with ⌊2πk⌋ drones (about one spacing apart); the last ring takes the
    rest."""
    sizes, left, k = [], n, 0
    while left > 0:
        take = min(left, 1 if k == 0 else int(2 * math.pi * k))
        sizes.append(take)
        left -= take
        k += 1
    return sizes


def shape_cone(n, params, config) -> np.ndarray:
    """Rings of radius k·spacing, ``layer_height_m`` apart; apex on top (or at the bottom when
    ``inverted``); the lowest ring at ``height_m``."""
    spacing, layer = _spacing(params, config), params["layer_height_m"]
    sizes = ring_sizes(n)
    rows = []
    for k, count in enumerate(sizes):
        level = k if params["inverted"] else len(sizes) - 1 - k
        ring = circle_points(count, k * spacing, params["height_m"] + level * layer)
        rows.append(ring)
    return np.concatenate(rows)


def shape_line(n, params, config) -> np.ndarray:
    """A straight line along ``axis``, ``spacing_m`` apart, at ``height_m``."""
    offsets = (np.arange(n) - (n - 1) / 2) * _spacing(params, config)
    points = np.zeros((n, 3))
    points[:, 0 if params["axis"] == "x" else 1] = offsets
    points[:, 2] = params["height_m"]
    return points


def grid_points(n: int, columns: int, spacing: float, height: float) -> np.ndarray:
    """``n`` points row by row on a horizontal grid of ``columns`` columns, centred, shape (n, 3)."""
    rows = math.ceil(n / columns)
    index = np.arange(n)
    x = (index % columns - (columns - 1) / 2) * spacing
    y = (index // columns - (rows - 1) / 2) * spacing
    return np.stack([x, y, np.full(n, height)], axis=1)


def shape_grid(n, params, config) -> np.ndarray:
    """A horizontal grid with ``columns`` columns (0: as square as possible)."""
    columns = params["columns"] or math.ceil(math.sqrt(n))
    return grid_points(n, min(columns, n), _spacing(params, config), params["height_m"])


def shape_layers(n, params, config) -> np.ndarray:
    """``layers`` stacked grids ``layer_height_m`` apart, the lowest at ``height_m``; every
    other layer is shifted by half a spacing in x and y so drones are not right above each
    other."""
    spacing, layers = _spacing(params, config), min(params["layers"], n)
    per_layer = math.ceil(n / layers)
    # Every layer, a partial last one too, takes its points from the same full grid, so the
    # half-spacing stagger between layers holds everywhere.
    full = grid_points(per_layer, math.ceil(math.sqrt(per_layer)), spacing, 0.0)
    rows = []
    for level in range(layers):
        count = min(per_layer, n - level * per_layer)
        if count <= 0:
            break
        grid = full[:count].copy()
        grid[:, :2] += (level % 2) * spacing / 2
        grid[:, 2] = params["height_m"] + level * params["layer_height_m"]
        rows.append(grid)
    return np.concatenate(rows)


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` nearly evenly spread points on the unit sphere (golden-angle spiral), shape (n, 3)."""
    if n == 1:
        return np.zeros((1, 3))
    z = 1 - 2 * (np.arange(n) + 0.5) / n
    angle = math.pi * (3 - math.sqrt(5)) * np.arange(n)
    ring = np.sqrt(1 - z * z)
    return np.stack([ring * np.cos(angle), ring * np.sin(angle), z], axis=1)


def shape_sphere(n, params, config) -> np.ndarray:
    """A sphere centred at ``height_m``; ``radius_m`` 0 picks the smallest radius that keeps
    ``config.spacing`` and the envelope between neighbours (both scale linearly with it)."""
    unit = fibonacci_sphere(n)
    radius = params["radius_m"]
    if not radius and n > 1:
        euclid = closest_pair(unit, np.ones(3))[2]
        scaled = closest_pair(unit, config.theta)[2]
        radius = max(config.spacing / euclid, 1.0 / scaled) * (1 + 1e-6)
    return unit * radius + np.array([0.0, 0.0, params["height_m"]])


def _fit_to_arena(points: np.ndarray, start: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """Centre ``points`` (shape (n, 3)) over the group's centroid in x, y, moved inward just
    enough to fit the arena; fail with numbers when the shape is larger than the arena or its
    heights leave it."""
    lo, hi = config.flight_arena.lo, config.flight_arena.hi
    extent = points.max(axis=0) - points.min(axis=0)
    for axis, name in ((0, "x"), (1, "y")):
        if extent[axis] > hi[axis] - lo[axis] + TOLERANCE:
            raise PrimitiveFailure(
                f"the formation is {extent[axis]:.2f} m across in {name}, the arena only "
                f"{hi[axis] - lo[axis]:.2f} m ({lo[axis]:.2f}..{hi[axis]:.2f} m)")
    z_low, z_high = points[:, 2].min(), points[:, 2].max()
    if z_low < lo[2] - TOLERANCE or z_high > hi[2] + TOLERANCE:
        raise PrimitiveFailure(
            f"the formation spans z = {z_low:.2f}..{z_high:.2f} m, outside the arena "
            f"z {lo[2]:.2f}..{hi[2]:.2f} m")
    middle = (points.max(axis=0) + points.min(axis=0)) / 2
    centre = start.mean(axis=0)
    shift = np.zeros(3)
    for axis in (0, 1):
        half = extent[axis] / 2
        shift[axis] = np.clip(centre[axis], lo[axis] + half, hi[axis] - half) - middle[axis]
    return points + shift


def _check_separation(points: np.ndarray, config: SwarmConfig) -> None:
    if points.shape[0] < 2:
        return
    i, j, scaled = closest_pair(points, config.theta)
    if scaled < 1 - TOLERANCE:
        gap = np.linalg.norm(points[i] - points[j])
        raise PrimitiveFailure(
            f"two of its points would be {gap:.2f} m apart, inside the drones' envelope (scaled "
            f"distance {scaled:.2f} < 1; radii {list(config.radii)} m): increase the spacing")


def _sized_to_fit(shape: Callable[..., np.ndarray], n: int, params, start: np.ndarray,
                  config: SwarmConfig) -> np.ndarray:
    """``shape``'s points fitted to the arena. A formation given no size of its own
    (``spacing_m`` / ``radius_m`` 0) that does not fit at the configured spacing is drawn
    tighter, as far as the drones keep :data:`~swarmgpt.motion.clearance.BEAT_CLEARANCE` at its
    end: a 50-drone circle at 0.6 m is 9.6 m across, one at 0.45 m fits a 7.2 m room."""
    try:
        return _fit_to_arena(shape(n, params, config), start, config)
    except PrimitiveFailure:
        if params.get("spacing_m") or params.get("radius_m"):
            raise
    room = np.subtract(config.flight_arena.hi, config.flight_arena.lo)
    sized = config
    for _ in range(FIT_ATTEMPTS):
        points = shape(n, params, sized)
        extent = np.ptp(points, axis=0)
        if np.all(extent <= room + TOLERANCE):
            break
        # Sizes grow about linearly with the spacing (a star's tips and a cone's layers do not).
        sized = dataclasses.replace(sized, spacing=sized.spacing * float(np.min(room / np.maximum(extent, TOLERANCE))) * (1 - 1e-6))
    points = shape(n, params, sized)
    if not leaves_room(points, config.theta):
        # Too big at the spacing asked, too tight when drawn smaller: say the first.
        return _fit_to_arena(shape(n, params, config), start, config)
    return _fit_to_arena(points, start, config)


def _formation_planner(shape: Callable[..., np.ndarray], centred: bool = True):
    """A planner that flies the group into ``shape(n, params, config)`` (points, shape (n, 3))."""

    def plan(start, duration, params, config, drones) -> Path:
        n = start.shape[0]
        points = _sized_to_fit(shape, n, params, start, config) if centred else shape(n, params, config)
        _check_separation(points, config)
        return straight_path(start, assign(start, points, config.theta), duration)

    plan.__doc__ = shape.__doc__
    return plan


def shape_points(n, params, config) -> np.ndarray:
    """The given points, in the arena's coordinates."""
    points = np.asarray(params["points"], dtype=float).reshape(-1, 3)
    if points.shape[0] != n:
        raise PrimitiveFailure(f"{points.shape[0]} points given for {n} drones")
    outside = np.any((points < config.flight_arena.lo) | (points > config.flight_arena.hi), axis=1)
    if outside.any():
        k = int(np.argmax(outside))
        raise PrimitiveFailure(
            f"point {k} {points[k].round(3).tolist()} is outside the arena "
            f"{list(config.flight_arena.min)}..{list(config.flight_arena.max)}")
    return points


plan_form_circle = _formation_planner(shape_circle)
plan_form_star = _formation_planner(shape_star)
plan_form_cone = _formation_planner(shape_cone)
plan_form_line = _formation_planner(shape_line)
plan_form_grid = _formation_planner(shape_grid)
plan_form_layers = _formation_planner(shape_layers)
plan_form_sphere = _formation_planner(shape_sphere)
plan_form_points = _formation_planner(shape_points, centred=False)
