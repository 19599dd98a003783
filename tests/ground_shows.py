"""Synthetic ground-to-ground shows for the export tests: every drone stands on the floor,
climbs vertically, flies legs of a turning ring (the song from t = 0), descends vertically and
ends on the floor, with every segment a rest-to-rest minimum-jerk move (p, v, a, j continuous).
Built directly as :class:`Trajectories` (the safety filter is tested elsewhere). No tests here.
"""

from __future__ import annotations

import numpy as np

from swarmgpt.config import Arena, SwarmConfig
from swarmgpt.safety.types import Trajectories

GROUND_Z = 0.02  # m, a Crazyflie's centre when it stands on the floor
FLOOR = Arena((-3.0, -3.0, 0.0), (3.0, 3.0, 2.5))


def _min_jerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shape 10s³ − 15s⁴ + 6s⁵ on s ∈ [0, 1] and its first two derivatives in s."""
    s = np.clip(s, 0.0, 1.0)
    return (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, 30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4,
            60 * s - 180 * s ** 2 + 120 * s ** 3)


def _ring(n: int, angle: float, radius: float, height: float, lift: float) -> np.ndarray:
    """Drones on a ring turned by ``angle``; odd drones ``lift`` m higher: (n, 3)."""
    phase = 2 * np.pi * np.arange(n) / n + angle
    return np.stack([radius * np.cos(phase), radius * np.sin(phase),
                     height + lift * (np.arange(n) % 2)], axis=-1)


def waypoint_motion(times: np.ndarray, points: np.ndarray, t: np.ndarray):
    """Rest-to-rest minimum-jerk moves through ``points`` (N, K, 3) reached at ``times`` (K,).

    Returns:
        pos, vel, acc at ``t`` (T,): each (N, T, 3).
    """
    pos = np.repeat(points[:, :1], t.size, axis=1).astype(float)
    vel, acc = np.zeros_like(pos), np.zeros_like(pos)
    for k in range(1, times.size):
        span = times[k] - times[k - 1]
        s = (t - times[k - 1]) / span
        inside = (s > 0) & (s <= 1)
        shape, rate, curve = _min_jerk(s[inside])
        step = (points[:, k] - points[:, k - 1])[:, None, :]
        pos[:, t > times[k - 1]] = points[:, k - 1][:, None, :]
        pos[:, inside] += step * shape[None, :, None]
        vel[:, inside] = step * rate[None, :, None] / span
        acc[:, inside] = step * curve[None, :, None] / span ** 2
    pos[:, t > times[-1]] = points[:, -1][:, None, :]
    return pos, vel, acc


def ground_show(n_drones: int = 3, legs: int = 4, leg_s: float = 3.0, climb_s: float = 3.0,
                descent_s: float = 3.0, radius: float = 1.5, height: float = 1.2,
                lift: float = 0.3, rate_hz: float = 100.0,
                control_rate_hz: float = 8.0) -> tuple[Trajectories, SwarmConfig]:
    """A show from the floor and back: liftoff at t = −(climb_s + 1), the song from t = 0,
    ``legs`` quarter-eighth turns of ``leg_s`` each, a 1 s hover, the descent, 0.5 s at rest.

    Returns:
        the trajectories (t[0] < 0; first and last samples on the ground at z = GROUND_Z;
        ``phases`` = liftoff, airborne, landing (the descent begins), touchdown) and a config
        whose arena floor is z = 0, whose start layout is the ring at t = 0 and whose default
        ground spots are the first samples; the drones land on other spots of the ring.
    """
    start = _ring(n_drones, 0.0, radius, height, lift)
    ring = [_ring(n_drones, np.pi / 4 * k, radius, height, lift) for k in range(legs + 1)]
    below = lambda p: np.column_stack([p[:, :2], np.full(p.shape[0], GROUND_Z)])  # noqa: E731
    points = np.stack([below(start), start, start, *ring[1:], ring[-1], below(ring[-1]),
                       below(ring[-1])], axis=1)
    show_end = legs * leg_s
    times = np.array([-(climb_s + 1.0), -1.0, 0.0, *(leg_s * np.arange(1, legs + 1)),
                      show_end + 1.0, show_end + 1.0 + descent_s, show_end + 1.5 + descent_s])
    t = times[0] + np.arange(int(round((times[-1] - times[0]) * rate_hz)) + 1) / rate_hz
    pos, vel, acc = waypoint_motion(times, points, t)
    steps = int(round((times[-1] - times[0]) * control_rate_hz)) + 1
    tc = times[0] + np.arange(steps) / control_rate_hz
    ref_pos, ref_vel, _ = waypoint_motion(times, points, tc)
    trajectories = Trajectories(
        rate_hz=rate_hz, t=t, pos=pos, vel=vel, acc=acc, control_rate_hz=control_rate_hz,
        ref_pos=ref_pos, ref_vel=ref_vel, iterations=np.ones((steps, n_drones), int),
        converged=np.ones((steps, n_drones), bool), residual=np.zeros((steps, n_drones)),
        fallback=np.zeros((steps, n_drones), int),
        phases=np.array([times[0], times[1], times[legs + 3], times[legs + 4]]))
    return trajectories, SwarmConfig(positions=start, arena=FLOOR)


def save_ground_show(folder, song, n_drones: int = 3):
    """Save :func:`ground_show` as a show folder (one version, certified by ``safety.certify``)
    with ``song`` (at least 12 s long) and beats every 0.5 s: a show the flight exports take.

    Returns:
        the saved :class:`swarmgpt.show.Show`.
    """
    from swarmgpt import safety
    from swarmgpt.motion.types import Action, Choreography, Reference
    from swarmgpt.music.types import analysis_from_beats
    from swarmgpt.show import ShowVersion, now_iso, save_new_show

    trajectories, config = ground_show(n_drones)
    legs, leg_s = 4, 3.0
    tc = trajectories.t[0] + np.arange(trajectories.ref_pos.shape[1]) / trajectories.control_rate_hz
    beats = np.arange(0.5, 12.0, 0.5)
    waypoint_beats = np.array([5, 11, 17])  # the ends of the first three legs: 3, 6, 9 s
    times = beats[waypoint_beats]
    at = np.searchsorted(tc, times)
    reference = Reference(rate_hz=trajectories.control_rate_hz, t=tc, pos=trajectories.ref_pos,
                          vel=trajectories.ref_vel, waypoint_times=times,
                          waypoint_pos=trajectories.ref_pos[:, at], waypoint_mask=np.ones((n_drones, at.size), bool),
                          waypoint_beats=waypoint_beats, phases=trajectories.phases)
    report = safety.certify(trajectories, config, reference)
    choreography = Choreography("primitives", (Action("rotate", "all", 0, int(beats.size) - 1,
                                                      {"angle_deg": 45.0 * legs, "axis": "z"}),))
    version = ShowVersion(number=1, choreography=choreography, reference=reference,
                          trajectories=trajectories, report=report,
                          note=f"ground-to-ground test show ({legs} legs of {leg_s} s)", created=now_iso())
    return save_new_show(folder, song, analysis_from_beats(beats, ["C:maj"] * beats.size, 12.0),
                         config, version)
