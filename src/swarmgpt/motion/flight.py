"""From the ground and back to it: the take-off before the song and the landing after it.

A real show starts with every drone standing on the floor and ends with every drone on the floor
again. Show time is song time (beat 0 at t = 0), so the take-off happens at t < 0:

    liftoff        every drone on its ground spot ``config.ground``, climbing vertically
    airborne       at the start layout ``config.positions``; hover until the song starts
    t = 0 …        the choreography (:func:`swarmgpt.motion.render`)
    landing        after the song: fly at height to the air spot above a ground spot (ground
                   spots assigned to drones by optimal assignment), hover, descend vertically
    touchdown      on the ground; the reference rests there a moment more

Every segment is a minimum-jerk straight line (zero velocity and acceleration at both ends), at
rates a Crazyflie flies comfortably: climbing at 0.4 m/s and descending at 0.3 m/s on average.
The result is one :class:`~swarmgpt.motion.types.Reference` over the whole flight, with
``phases`` = [liftoff, airborne, landing, touchdown] and two more timed waypoints (airborne at the
start layout, touchdown on the ground spot, beat index :data:`NOT_A_BEAT`); the safety filter and
the certificate treat it like every other second of the show.
"""

from __future__ import annotations

import math

import numpy as np
from swarmgpt.config import SwarmConfig
from swarmgpt.motion.formations import assignment
from swarmgpt.motion.path import straight_path
from swarmgpt.motion.types import Reference

CLIMB_SPEED = 0.4  # m/s, average over the take-off climb
DESCENT_SPEED = 0.3  # m/s, average over the final descent: slower, near the floor
TRANSIT_PEAK_SPEED = 0.8  # m/s, peak of a minimum-jerk move at height (1.875 × its average)
MIN_VERTICAL_S = 2.0  # s, shortest climb or descent
MIN_TRANSIT_S = 2.0  # s, shortest move at height
SETTLE_S = 1.0  # s, hover after the take-off and before the descent
REST_S = 1.0  # s, on the ground after touchdown, still part of the certified trajectory
#: Beat index of the take-off and landing waypoints, which belong to no beat.
NOT_A_BEAT = -1
#: Peak speed of a minimum-jerk move relative to its average speed.
_MIN_JERK_PEAK = 1.875


def _steps(seconds: float, rate_hz: float) -> int:
    """Whole control steps covering ``seconds``."""
    return int(math.ceil(seconds * rate_hz - 1e-9))


def _vertical_steps(start: np.ndarray, end: np.ndarray, speed: float, rate_hz: float) -> int:
    height = float(np.abs(end[:, 2] - start[:, 2]).max())
    return _steps(max(MIN_VERTICAL_S, height / speed), rate_hz)


def _transit_steps(start: np.ndarray, end: np.ndarray, rate_hz: float) -> int:
    """Steps of a move at height; 0 when nothing moves."""
    distance = float(np.linalg.norm(end - start, axis=1).max())
    if distance < 1e-9:
        return 0
    return _steps(max(MIN_TRANSIT_S, _MIN_JERK_PEAK * distance / TRANSIT_PEAK_SPEED), rate_hz)


def _segment(start: np.ndarray, end: np.ndarray, steps: int, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples 1 … steps of a minimum-jerk move from ``start`` to ``end`` (both (N, 3)).

    Returns:
        pos, vel, each shape (N, steps, 3).
    """
    if steps == 0:
        return np.zeros((start.shape[0], 0, 3)), np.zeros((start.shape[0], 0, 3))
    duration = steps / rate_hz
    pos, vel, _ = straight_path(start, end, duration).derivatives(np.arange(1, steps + 1) / rate_hz)
    return pos, vel


def _hold(point: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` samples resting at ``point`` (N, 3)."""
    return np.repeat(point[:, None], steps, axis=1), np.zeros((point.shape[0], steps, 3))


def air_spots(config: SwarmConfig) -> np.ndarray:
    """Above each ground spot at its start height: where a take-off's climb ends and a
    landing's descent begins, shape (N, 3), m."""
    return np.column_stack([config.ground[:, :2], config.positions[:, 2]])


def landing_spots(final: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """Which ground spot each drone lands on: the assignment of drones to air spots that
    minimises the summed squared envelope-scaled distance from where the song leaves them, so
    that the transit, flown on one time law, keeps the drones apart (see
    :func:`swarmgpt.motion.formations.assign`).

    Args:
        final: positions at the end of the song, shape (N, 3), m.

    Returns:
        the index of each drone's ground spot, shape (N,).
    """
    return assignment(final, air_spots(config), config.theta)


def ground_to_ground(show: Reference, config: SwarmConfig) -> Reference:
    """The whole flight: take-off to the show's start, the show, landing to the ground.

    Args:
        show: the choreography's reference, from t = 0 (drones at ``config.positions``) to the
            song's end, sampled at the control rate.
        config: the swarm: ground spots, start layout.

    Returns:
        the reference from liftoff (t < 0) to touchdown plus a rest, at the same rate, with
        ``phases`` set.
    """
    rate = float(show.rate_hz)
    ground, air, start = config.ground, air_spots(config), np.asarray(show.pos[:, 0], dtype=float)
    climb = _vertical_steps(ground, air, CLIMB_SPEED, rate)
    move = _transit_steps(air, start, rate)
    settle = _steps(SETTLE_S, rate)
    parts_before = [_segment(ground, air, climb, rate), _segment(air, start, move, rate),
                    _hold(start, settle)]
    before = sum(p[0].shape[1] for p in parts_before)

    final = np.asarray(show.pos[:, -1], dtype=float)
    spots = landing_spots(final, config)
    landing_air, landing_ground = air[spots], ground[spots]
    transit = _transit_steps(final, landing_air, rate)
    descent = _vertical_steps(landing_air, landing_ground, DESCENT_SPEED, rate)
    parts_after = [_hold(final, settle), _segment(final, landing_air, transit, rate),
                   _hold(landing_air, settle), _segment(landing_air, landing_ground, descent, rate),
                   _hold(landing_ground, _steps(REST_S, rate))]

    first = ([ground[:, None]], [np.zeros((ground.shape[0], 1, 3))])
    pos = np.concatenate(first[0] + [p[0] for p in parts_before] + [show.pos[:, 1:]]
                         + [p[0] for p in parts_after], axis=1)
    vel = np.concatenate(first[1] + [p[1] for p in parts_before] + [show.vel[:, 1:]]
                         + [p[1] for p in parts_after], axis=1)
    t0 = float(show.t[0]) - before / rate
    t = t0 + np.arange(pos.shape[1]) / rate
    end_of_show = float(show.t[-1])
    airborne = t0 + (climb + move) / rate
    landing = end_of_show + settle / rate
    touchdown = landing + (transit + settle + descent) / rate

    n = config.n_drones
    waypoint_times = np.concatenate([[airborne], show.waypoint_times, [touchdown]])
    waypoint_pos = np.concatenate([start[:, None], show.waypoint_pos, landing_ground[:, None]], axis=1)
    waypoint_mask = np.concatenate([np.ones((n, 1), bool), show.waypoint_mask, np.ones((n, 1), bool)], axis=1)
    waypoint_beats = np.concatenate([[NOT_A_BEAT], show.waypoint_beats, [NOT_A_BEAT]]).astype(int)
    return Reference(rate_hz=rate, t=t, pos=pos, vel=vel, waypoint_times=waypoint_times,
                     waypoint_pos=waypoint_pos, waypoint_mask=waypoint_mask,
                     waypoint_beats=waypoint_beats,
                     phases=np.array([t0, airborne, landing, touchdown]))
