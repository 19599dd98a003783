"""crazyflow rollouts of analytic shows: tracking, the simulator's z offset, contacts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from swarmgpt.errors import SimulationError
from swarmgpt.sim import simulate
from test_sim_factory import circle_trajectories, config_for

N_DRONES = 4  # one swarm size for every test here: the scene is built and compiled once


@pytest.fixture(scope="module")
def circle():
    trajectories = circle_trajectories(N_DRONES, duration=12.0)
    reports = []
    result = simulate(trajectories, config_for(trajectories),
                      progress=lambda fraction, message: reports.append((fraction, message)))
    return trajectories, result, reports


def test_separated_drones_track_closely_without_contacts(circle):
    trajectories, result, _ = circle
    assert result.pos.shape == (N_DRONES, 1201, 3)
    assert result.t[0] == 0.0 and result.t[-1] == pytest.approx(12.0)
    # The reference is the trajectory itself, resampled at the 100 Hz command rate.
    np.testing.assert_allclose(result.reference, trajectories.pos, atol=1e-9)
    assert result.error_overall_mean_m < 0.04
    assert result.error_overall_max_m < 0.08
    assert np.all(result.error_mean_m < 0.04) and result.error_mean_m.shape == (N_DRONES,)
    assert result.contacts == ()


def test_z_offset_is_measured_reported_and_compensated(circle):
    trajectories, compensated, _ = circle
    raw = simulate(trajectories, config_for(trajectories), compensate_z=False)
    # crazyflow's known mismatch: the drones hover several cm above their z reference.
    assert 0.03 < raw.z_offset_m < 0.15
    raw_z = np.median(raw.pos[..., 2] - raw.reference[..., 2])
    assert raw_z == pytest.approx(raw.z_offset_m, abs=0.01)
    assert not raw.z_compensated and "not compensated" in raw.notes[0]
    # Measured on the first 10 s only, the offset agrees with the whole flight's.
    assert compensated.z_offset_m == pytest.approx(raw.z_offset_m, abs=0.005)
    assert compensated.z_compensated and any("lowered" in n for n in compensated.notes)
    assert compensated.error_overall_mean_m < 0.5 * raw.error_overall_mean_m
    assert abs(np.median(compensated.pos[..., 2] - compensated.reference[..., 2])) < 0.02


def test_progress_is_reported_in_order(circle):
    _, _, reports = circle
    fractions = [f for f, _ in reports]
    assert fractions[0] == 0.0 and fractions[-1] == 1.0
    assert fractions == sorted(fractions) and len(fractions) >= 4
    assert "tracking error" in reports[-1][1]


def test_forced_collision_is_reported_as_contact():
    trajectories = circle_trajectories(N_DRONES, duration=6.0, omega=0.0, bob=0.0)
    t = trajectories.t
    pos = trajectories.pos.copy()
    vel = np.zeros_like(pos)
    # Drone 1 flies straight into drone 0's hover point between t = 1 s and 4 s.
    start, target = pos[1, 0].copy(), pos[0, 0].copy()
    s = np.clip((t - 1.0) / 3.0, 0.0, 1.0)
    smooth = s * s * (3 - 2 * s)
    pos[1] = start + smooth[:, None] * (target - start)
    # Drone 3 drops to the floor over the same time, away from its ground spot (a crash: a
    # drone standing on its ground spot touches the floor by design).
    pos[3, :, 2] = pos[3, 0, 2] * (1 - smooth)
    outward = pos[3, 0, :2] / np.linalg.norm(pos[3, 0, :2])
    pos[3, :, :2] += 0.3 * smooth[:, None] * outward
    vel[[1, 3]] = np.gradient(pos[[1, 3]], t, axis=1)
    crash = dataclasses.replace(trajectories, pos=pos, vel=vel, acc=np.gradient(vel, t, axis=1))
    result = simulate(crash, config_for(trajectories))
    assert ("drone:0", "drone:1") in result.contact_pairs()
    first = min(c.t for c in result.contacts if c.bodies == ("drone:0", "drone:1"))
    assert 1.0 < first < 4.5
    assert ("drone:3", "world") in result.contact_pairs()  # the floor
    assert {c.bodies for c in result.collisions()} == {("drone:0", "drone:1")}
    assert result.summary()["drone_collisions"] == len(result.collisions())
    assert all("drone:2" not in c.bodies for c in result.contacts)


def test_bad_input_names_the_problem():
    trajectories = circle_trajectories(N_DRONES, duration=1.0)
    with pytest.raises(SimulationError, match="3 drones, but the swarm config has 4"):
        simulate(circle_trajectories(3, duration=1.0), config_for(trajectories))
    broken = trajectories.pos.copy()
    broken[2, 10, 1] = np.nan
    with pytest.raises(SimulationError, match=r"trajectories\.pos: contains NaN"):
        simulate(dataclasses.replace(trajectories, pos=broken), config_for(trajectories))
