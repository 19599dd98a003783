"""Rendering a validated choreography into the reference trajectories r_n(t)."""

from __future__ import annotations

import numpy as np

from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ChoreographyError
from swarmgpt.motion.timeline import ActionTimeline, action_drones
from swarmgpt.motion.types import Choreography, Reference
from swarmgpt.motion.validate import planned_actions, show_end, waypoint_timeline
from swarmgpt.music.types import MusicAnalysis


def _action_waypoints(choreography: Choreography, n_drones: int) -> tuple[np.ndarray, np.ndarray]:
    """Beats where some action starts or ends, shape (W,), and which drones each binds,
    shape (n_drones, W), bool."""
    beats = np.unique([b for a in choreography.actions for b in (a.start_beat, a.end_beat)]).astype(int)
    mask = np.zeros((n_drones, beats.size), dtype=bool)
    for action in choreography.actions:
        drones = action_drones(action, n_drones)
        for beat in (action.start_beat, action.end_beat):
            mask[drones, np.searchsorted(beats, beat)] = True
    return beats, mask


def render(choreography: Choreography, analysis: MusicAnalysis, config: SwarmConfig,
           rate_hz: float | None = None) -> Reference:
    """Sample the choreography's reference positions and velocities for every drone.

    The show runs from t = 0 (drones at ``config.positions``, holding until their first action)
    to the song's end. Positions and velocities are continuous everywhere: every primitive
    starts and ends at rest, and waypoints are joined by a C¹ monotone cubic.

    Args:
        choreography: a validated choreography (from ``parse_choreography``).
        analysis: the song; its beats time the actions.
        config: the swarm.
        rate_hz: sample rate, Hz; defaults to the safety filter's rate ``config.filter.rate_hz``.

    Returns:
        the :class:`Reference`, with timed waypoints at every beat where an action starts or
        ends (masked to the drones it binds) or at every waypoint beat (all drones).

    Raises:
        ChoreographyError: when an action cannot be planned (only for unvalidated input).
    """
    rate = float(rate_hz or config.filter.rate_hz)
    end = show_end(analysis)
    t = np.arange(int(np.floor(end * rate + 1e-9)) + 1) / rate
    if choreography.modality == "waypoints":
        timeline = waypoint_timeline(choreography.waypoints, analysis, config)
        beats = np.array([w.beat for w in choreography.waypoints], dtype=int)
        mask = np.ones((config.n_drones, beats.size), dtype=bool)
    else:
        planned, failures = planned_actions(list(enumerate(choreography.actions)), analysis, config)
        if failures:
            raise ChoreographyError([f"action {i}: {message}" for i, message in failures])
        timeline = ActionTimeline(np.asarray(config.positions, dtype=float), tuple(planned))
        beats, mask = _action_waypoints(choreography, config.n_drones)
    pos, vel = timeline.evaluate(t)
    waypoint_times = analysis.beat_times[beats] if beats.size else np.zeros(0)
    waypoint_pos = timeline.evaluate(waypoint_times)[0] if beats.size else np.zeros((config.n_drones, 0, 3))
    return Reference(rate_hz=rate, t=t, pos=pos, vel=vel, waypoint_times=np.asarray(waypoint_times, dtype=float),
                     waypoint_pos=waypoint_pos, waypoint_mask=mask, waypoint_beats=beats)
