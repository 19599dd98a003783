"""From the ground back to the ground: the take-off before the song and the landing after it,
rendered, filtered and certified like the rest of the show."""

import numpy as np
import pytest

from swarmgpt.config import GROUND_HEIGHT, load_config
from swarmgpt.motion import ground_to_ground, parse_choreography, render
from swarmgpt.motion.flight import CLIMB_SPEED, DESCENT_SPEED, NOT_A_BEAT
from swarmgpt.music.types import analysis_from_beats
from swarmgpt.safety import certify, filter_reference

BEAT = 0.5


@pytest.fixture(scope="module")
def config():
    return load_config(drones=6)


@pytest.fixture(scope="module")
def flight(config):
    """A short show that ends in a circle (away from the start layout), with its flight."""
    analysis = analysis_from_beats(np.arange(24) * BEAT, duration=12.0)
    choreography = parse_choreography({"actions": [
        {"primitive": "form_circle", "drones": "all", "start_beat": 0, "end_beat": 12,
         "params": {"height_m": 1.4, "radius_m": 1.2}},
        {"primitive": "rotate", "drones": "all", "start_beat": 12, "end_beat": 23,
         "params": {"angle_deg": 120}}]}, analysis, config)
    show = render(choreography, analysis, config)
    return show, ground_to_ground(show, config)


def test_the_flight_starts_and_ends_on_the_ground_and_keeps_the_song_on_time(flight, config):
    show, whole = flight
    liftoff, airborne, landing, touchdown = whole.phases
    assert whole.t[0] == liftoff < airborne < 0.0 < show.t[-1] < landing < touchdown < whole.t[-1]
    np.testing.assert_allclose(np.diff(whole.t), 1 / whole.rate_hz, atol=1e-12)
    # Song time is show time: every sample of the show is there, at its own time.
    k0 = int(np.argmin(np.abs(whole.t)))
    assert whole.t[k0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(whole.pos[:, k0:k0 + show.pos.shape[1]], show.pos)
    # On the ground below the start layout, 2 cm above the floor, at rest.
    np.testing.assert_allclose(whole.pos[:, 0], config.ground)
    assert np.allclose(config.ground[:, 2], config.arena.min[2] + GROUND_HEIGHT)
    np.testing.assert_allclose(whole.vel[:, 0], 0.0)
    # Landed on the ground spots, each spot taken by one drone, at rest.
    landed = whole.pos[:, -1]
    order = np.lexsort(landed[:, :2].T[::-1])
    np.testing.assert_allclose(landed[order], config.ground[np.lexsort(config.ground[:, :2].T[::-1])])
    np.testing.assert_allclose(whole.vel[:, -1], 0.0, atol=1e-9)


def test_climb_and_descent_are_vertical_at_crazyflie_rates(flight, config):
    _, whole = flight
    liftoff, airborne, landing, touchdown = whole.phases
    climb = config.positions[:, 2] - config.ground[:, 2]
    up = (whole.t >= liftoff) & (whole.t <= airborne)
    np.testing.assert_allclose(whole.pos[:, up, :2], np.repeat(whole.pos[:, :1, :2], up.sum(), axis=1))
    assert airborne - liftoff >= climb.max() / CLIMB_SPEED - 1e-9
    # The last move ends straight above the landing spot, then goes straight down.
    landed = whole.pos[:, -1]
    moving_sideways = np.linalg.norm(whole.pos[:, :, :2] - landed[:, None, :2], axis=-1) > 1e-9
    last_sideways = whole.t[np.flatnonzero(moving_sideways.any(axis=0))[-1]]
    assert landing < last_sideways < touchdown
    assert touchdown - last_sideways >= climb.max() / DESCENT_SPEED - 1e-9
    assert np.abs(whole.vel[..., 2]).max() <= 1.875 * max(CLIMB_SPEED, DESCENT_SPEED) + 1e-6


def test_take_off_and_landing_waypoints_are_enforced(flight, config):
    show, whole = flight
    beats = whole.waypoint_beats
    assert beats[0] == NOT_A_BEAT and beats[-1] == NOT_A_BEAT
    np.testing.assert_allclose(whole.waypoint_pos[:, 0], show.pos[:, 0])
    np.testing.assert_allclose(whole.waypoint_pos[:, -1], whole.pos[:, -1])
    assert whole.waypoint_mask[:, [0, -1]].all()
    np.testing.assert_array_equal(whole.waypoint_beats[1:-1], show.waypoint_beats)


def test_the_whole_flight_is_filtered_and_certified_with_its_phases(flight, config):
    _, whole = flight
    trajectories = filter_reference(whole, config)
    assert trajectories.t[0] == pytest.approx(whole.t[0])
    np.testing.assert_allclose(trajectories.phases, whole.phases)
    report = certify(trajectories, config, whole)
    assert report.safe and report.on_beat, [v.message for v in report.violations]
    assert set(report.phases) == {"take-off", "landing"}
    for phase in report.phases.values():
        assert phase["min_scaled_distance"] >= 1.0
    # Standing on the ground is inside the arena: the floor is part of the room.
    assert trajectories.pos[..., 2].min() >= config.arena.min[2] - 1e-9
    assert abs(trajectories.pos[:, 0, 2] - config.ground[:, 2]).max() < 1e-9
    assert abs(trajectories.pos[:, -1, 2] - config.ground[:, 2]).max() < 2e-3
