"""Planners of the relative motions: each moves a group of drones from where they are.

Every planner has the signature ``plan(start, duration, params, config, drones) -> Path`` where
``start`` (shape (n, 3), m) holds the group's positions at the action's start, ``duration`` is the
action's length in s, ``params`` the primitive's resolved parameters (units as the registry states),
and ``drones`` (shape (n,)) the global drone numbers (for messages only).

The generators follow the paper's form T(c, t) = M(c) + Σ_p [A_p(c) sin ω_p φ + B_p(c) cos ω_p φ]
+ Σ_q C_q(c) φ^q, with the interpretable parameters (degrees, turns, metres to rise) converted
into the amplitudes here. The phase φ is driven by the minimum-jerk time law :func:`ease`, so
every motion starts and ends at rest and joins its neighbours with continuous velocity.
"""

from __future__ import annotations

import math
import numpy as np

from swarmgpt.motion.path import Path, PrimitiveFailure, ease, straight_path

AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
#: Drones closer than this to a rotation axis are treated as on it, m.
ON_AXIS = 1e-9


def rotate_about(offsets: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate offset vectors about a unit axis (Rodrigues), in the paper's periodic form.

    r(θ) = M + A sin θ + B cos θ with M = k(k·r), A = k × r, B = r − k(k·r).

    Args:
        offsets: r, shape (n, 3), m, relative to a point on the axis.
        axis: k, shape (3,), unit vector.
        angle: θ, shape (T,) (same for every drone) or (n, T), rad.

    Returns:
        rotated offsets, shape (n, T, 3), m.
    """
    along = np.outer(offsets @ axis, axis)  # M
    across = np.cross(axis, offsets)  # A
    radial = offsets - along  # B
    angle = np.broadcast_to(angle, (offsets.shape[0], np.shape(angle)[-1]))[..., None]
    return along[:, None, :] + across[:, None, :] * np.sin(angle) + radial[:, None, :] * np.cos(angle)


def _centroid(start: np.ndarray) -> np.ndarray:
    return start.mean(axis=0)


def plan_hold(start, duration, params, config, drones) -> Path:
    """Stay in place."""
    return Path(duration, lambda t: np.broadcast_to(start[:, None, :], (start.shape[0], t.shape[0], 3)).copy())


def plan_rotate(start, duration, params, config, drones) -> Path:
    """Rigid rotation of the group by ``angle_deg`` about ``axis`` through its centroid."""
    centre = _centroid(start)
    axis = AXES[params["axis"]]
    total = math.radians(params["angle_deg"])
    offsets = start - centre
    return Path(duration, lambda t: centre + rotate_about(offsets, axis, total * ease(t, duration)))


def plan_center(start, duration, params, config, drones) -> Path:
    """Translate the group so its centroid is over the arena centre (heights kept)."""
    shift = config.arena.center - _centroid(start)
    shift[2] = 0.0
    return straight_path(start, start + shift, duration)


def plan_move_z(start, duration, params, config, drones) -> Path:
    """Move the group straight up (dz > 0) or down by ``dz_m``."""
    return straight_path(start, start + np.array([0.0, 0.0, params["dz_m"]]), duration)


def plan_move(start, duration, params, config, drones) -> Path:
    """Fly one drone to the point (x_m, y_m, z_m)."""
    target = np.array([[params["x_m"], params["y_m"], params["z_m"]]])
    return straight_path(start, np.broadcast_to(target, start.shape), duration)


def plan_swap(start, duration, params, config, drones) -> Path:
    """Two drones exchange places along a half circle about their midpoint, always
    diametrically opposite, so they never close in on each other."""
    centre = _centroid(start)
    gap = start[1] - start[0]
    norm = np.linalg.norm(gap)
    if norm < ON_AXIS:
        raise PrimitiveFailure(f"drones {drones[0]} and {drones[1]} are at the same point; nothing to swap")
    direction = gap / norm
    # Turn about the axis perpendicular to the gap that is as vertical as possible: a horizontal
    # gap gives a horizontal half circle, a vertical gap a vertical one.
    axis = AXES["z"] - direction[2] * direction
    if np.linalg.norm(axis) < 1e-6:
        axis = AXES["x"]
    axis = axis / np.linalg.norm(axis)
    offsets = start - centre
    return Path(duration, lambda t: centre + rotate_about(offsets, axis, math.pi * ease(t, duration)))


def _horizontal_polar(start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre (3,), horizontal radius (n,) and angle (n,) of each drone about the group's
    vertical axis through its centroid."""
    centre = _centroid(start)
    rel = start[:, :2] - centre[:2]
    return centre, np.hypot(rel[:, 0], rel[:, 1]), np.arctan2(rel[:, 1], rel[:, 0])


def _polar_path(start: np.ndarray, duration: float, turn, radius, rise) -> Path:
    """Drones move in cylindrical coordinates about the group's vertical axis.

    ``turn(s)``, ``radius(s)``, ``rise(s)`` map the eased phase s (shape (T,)) to the angle added
    (rad), the horizontal radius (m) and the height added (m), each shape (n, T).
    """
    centre, _, angle0 = _horizontal_polar(start)

    def at(t: np.ndarray) -> np.ndarray:
        s = ease(t, duration)
        angle = angle0[:, None] + turn(s)
        r = radius(s)
        return np.stack([centre[0] + r * np.cos(angle), centre[1] + r * np.sin(angle),
                         start[:, 2:3] + rise(s)], axis=-1)

    return Path(duration, at)


def plan_spiral(start, duration, params, config, drones) -> Path:
    """Turn ``turns`` times about the group's vertical axis while the distance to it scales by
    ``radius_factor`` and the group climbs ``rise_m``."""
    _, r0, _ = _horizontal_polar(start)
    turns, factor, rise = params["turns"], params["radius_factor"], params["rise_m"]
    return _polar_path(
        start, duration,
        turn=lambda s: 2 * math.pi * turns * s[None, :],
        radius=lambda s: r0[:, None] * (1 + (factor - 1) * s[None, :]),
        rise=lambda s: rise * np.broadcast_to(s, (start.shape[0], s.shape[0])))


def plan_spiral_speed(start, duration, params, config, drones) -> Path:
    """Turn at ``rate_deg_s`` on average while the radius grows by ``growth_m_s`` on average."""
    _, r0, _ = _horizontal_polar(start)
    rate = math.radians(params["rate_deg_s"])
    growth = params["growth_m_s"] * duration
    final = r0 + growth
    if np.any(final < 0):
        k = int(np.argmin(final))
        raise PrimitiveFailure(
            f"drone {drones[k]} would pass through the centre: its radius {r0[k]:.2f} m shrinks by "
            f"{-growth:.2f} m (growth_m_s {params['growth_m_s']} over {duration:.2f} s)")
    return _polar_path(
        start, duration,
        turn=lambda s: rate * duration * s[None, :],
        radius=lambda s: r0[:, None] + growth * s[None, :],
        rise=lambda s: np.zeros((start.shape[0], s.shape[0])))


def plan_helix(start, duration, params, config, drones) -> Path:
    """Turn ``turns`` times about the group's vertical axis while climbing ``rise_m``; drones are
    also lifted by up to ``height_spread_m`` in order of their angle, so the group opens into a
    helical stair."""
    _, r0, angle0 = _horizontal_polar(start)
    fraction = np.mod(angle0, 2 * math.pi) / (2 * math.pi)
    turns, rise, spread = params["turns"], params["rise_m"], params["height_spread_m"]
    lift = rise + spread * fraction
    return _polar_path(
        start, duration,
        turn=lambda s: 2 * math.pi * turns * s[None, :],
        radius=lambda s: np.broadcast_to(r0[:, None], (r0.shape[0], s.shape[0])),
        rise=lambda s: lift[:, None] * s[None, :])


def plan_twister(start, duration, params, config, drones) -> Path:
    """A tornado: spin about the group's vertical axis at ``spin_deg_s`` on average, the
    innermost drones twice as fast as the outermost, while each drone climbs
    ``layer_spacing_m`` per ``config.spacing`` of distance from the axis (a funnel opening up)."""
    _, r0, _ = _horizontal_polar(start)
    outer = r0.max()
    gain = 2.0 - r0 / outer if outer > ON_AXIS else np.ones_like(r0)
    total = math.radians(params["spin_deg_s"]) * duration * gain
    lift = params["layer_spacing_m"] * r0 / config.spacing
    return _polar_path(
        start, duration,
        turn=lambda s: total[:, None] * s[None, :],
        radius=lambda s: np.broadcast_to(r0[:, None], (r0.shape[0], s.shape[0])),
        rise=lambda s: lift[:, None] * s[None, :])


def plan_zig_zag(start, duration, params, config, drones) -> Path:
    """Neighbouring columns (drones ranked by x, those at one x to the centimetre sharing a
    column) swing in opposite directions ``steps`` times, by ``offset_m`` sideways (y) and
    ``height_offset_m`` vertically, and end where they began.

    A column moves as one: alternating along y instead would swing drones one behind the other
    in a grid into each other (0.6 m apart, 0.3 m each way)."""
    _, column = np.unique(np.round(start[:, 0], 2), return_inverse=True)
    sign = np.where(column % 2 == 0, 1.0, -1.0)
    swing = np.array([0.0, params["offset_m"], params["height_offset_m"]])
    steps = params["steps"]

    def at(t: np.ndarray) -> np.ndarray:
        phase = np.sin(math.pi * steps * ease(t, duration))  # A sin(ω φ) with ω = π·steps
        return start[:, None, :] + sign[:, None, None] * swing * phase[None, :, None]

    return Path(duration, at)


def wave_frequency(speed: float, mu1: int, mu2: int, width: float, depth: float) -> float:
    """Angular frequency of mode (μ₁, μ₂) of a membrane of size a × b whose waves travel at c:
    ω = c π √(μ₁²/a² + μ₂²/b²), rad/s."""
    return speed * math.pi * math.sqrt((mu1 / width) ** 2 + (mu2 / depth) ** 2)


def wave_membrane(start: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The membrane a group of drones spans: each drone's coordinates (s₁, s₂) on it and its
    size (a, b), m. The membrane reaches half a spacing beyond the outermost drones so that
    the edge drones move too.

    Returns:
        s1, s2 (shape (n,)), a, b.
    """
    pad = spacing / 2
    low = start[:, :2].min(axis=0) - pad
    size = start[:, :2].max(axis=0) + pad - low
    return start[:, 0] - low[0], start[:, 1] - low[1], float(size[0]), float(size[1])


#: Fraction of a wave action spent fading the wave in (and again out) so that it starts and ends
#: at rest; in between it follows the membrane equation exactly.
WAVE_FADE = 0.2


def wave_fade(t: np.ndarray, duration: float) -> np.ndarray:
    """Envelope e(t) of a wave action: minimum-jerk rise over the first :data:`WAVE_FADE` of the
    action, 1 in the middle, minimum-jerk fall at the end. Shape as ``t``."""
    ramp = WAVE_FADE * duration
    rise = ease(np.clip(t, 0.0, ramp), ramp)
    fall = ease(np.clip(duration - t, 0.0, ramp), ramp)
    return np.minimum(rise, fall)


def plan_wave(start, duration, params, config, drones) -> Path:
    """A standing surface wave across the group's footprint:
    z = z₀ + e(t)·sin(μ₁πs₁/a)·sin(μ₂πs₂/b)·(a_μ sin ωt + b_μ cos ωt), with
    a_μ = amplitude·cos(phase), b_μ = amplitude·sin(phase), ω² = c²π²(μ₁²/a² + μ₂²/b²)."""
    mu1, mu2 = params["mu1"], params["mu2"]
    s1, s2, width, depth = wave_membrane(start, config.spacing)
    shape = np.sin(mu1 * math.pi * s1 / width) * np.sin(mu2 * math.pi * s2 / depth)
    omega = wave_frequency(params["speed_m_s"], mu1, mu2, width, depth)
    phase = math.radians(params["phase_deg"])
    a_mu, b_mu = params["amplitude_m"] * math.cos(phase), params["amplitude_m"] * math.sin(phase)

    def at(t: np.ndarray) -> np.ndarray:
        height = wave_fade(t, duration) * (a_mu * np.sin(omega * t) + b_mu * np.cos(omega * t))
        out = np.repeat(start[:, None, :], t.shape[0], axis=1)
        out[:, :, 2] += shape[:, None] * height[None, :]
        return out

    return Path(duration, at)

