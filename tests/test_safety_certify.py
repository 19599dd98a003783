"""The independent certificate on hand-made trajectories with known margins and violations."""

import dataclasses

import numpy as np
import pytest

from swarmgpt.config import GRAVITY, Arena, SwarmConfig
from swarmgpt.motion.types import Reference
from swarmgpt.safety import SafetyInputError, SafetyReport, Trajectories, certify
from swarmgpt.safety.certify import _pair_sweep

ARENA = Arena((-5.0, -5.0, 0.1), (5.0, 5.0, 3.0))
RATE = 100.0


#: The margins below are worked out for this envelope (Θ = 0.5, 0.5, 1.2 m).
RADII = (0.25, 0.25, 0.6)


def _config(n):
    return SwarmConfig(positions=np.column_stack([np.arange(n) * 1.0, np.zeros(n), np.ones(n)]), arena=ARENA,
                       radii=RADII)


def _trajectories(pos, rate=RATE):
    """Trajectories with velocity and acceleration taken from the positions (consistent)."""
    h = 1.0 / rate
    vel = np.gradient(pos, h, axis=1)
    acc = np.gradient(vel, h, axis=1)
    n, T, _ = pos.shape
    steps = 8
    return Trajectories(rate_hz=rate, t=np.arange(T) * h, pos=pos, vel=vel, acc=acc, control_rate_hz=8.0,
                        ref_pos=pos[:, ::12][:, :steps], ref_vel=vel[:, ::12][:, :steps],
                        iterations=np.zeros((steps, n), int), converged=np.ones((steps, n), bool),
                        residual=np.zeros((steps, n)), fallback=np.zeros((steps, n), int))


def test_static_pair_reports_exact_distances_and_is_safe():
    pos = np.zeros((2, 50, 3))
    pos[:, :, 2] = 1.0
    pos[1, :, 0] = 0.6  # Θx = 0.5 m: scaled distance 1.2
    report = certify(_trajectories(pos), _config(2))
    assert report.safe and report.violation_count == 0
    assert report.min_scaled_distance == pytest.approx(1.2)
    assert report.min_distance_m == pytest.approx(0.6)
    assert report.max_speed_mps == pytest.approx(0.0, abs=1e-12)
    assert report.min_thrust_mps2 == pytest.approx(GRAVITY) and report.max_thrust_mps2 == pytest.approx(GRAVITY)


def test_a_crossing_pair_is_a_collision_over_the_right_interval():
    t = np.arange(301) / RATE
    pos = np.zeros((2, t.size, 3))
    pos[:, :, 2] = 1.0
    pos[0, :, 0] = -1.5 + 1.0 * t  # meet at t = 1.5 s, passing 0.2 m apart in y
    pos[1, :, 0] = 1.5 - 1.0 * t
    pos[1, :, 1] = 0.2
    report = certify(_trajectories(pos), _config(2))
    assert not report.safe
    collisions = [v for v in report.violations if v.kind == "collision"]
    assert len(collisions) == 1 and collisions[0].drones == (0, 1)
    # Scaled distance < 1 while (2 − 2t_rel)² / 0.25 + 0.04 / 0.25 < 1, |x gap| < 0.5·√0.84.
    half_width = 0.5 * np.sqrt(1 - 0.04 / 0.25) / 2.0
    assert collisions[0].t_start == pytest.approx(1.5 - half_width, abs=0.011)
    assert collisions[0].t_end == pytest.approx(1.5 + half_width, abs=0.011)
    assert collisions[0].value == pytest.approx(0.4, abs=1e-3)  # 0.2 m / 0.5 m
    assert report.min_scaled_distance == pytest.approx(0.4, abs=1e-3)
    assert report.min_distance_m == pytest.approx(0.2, abs=1e-3)


def test_speed_acceleration_thrust_and_arena_violations_are_named():
    t = np.arange(201) / RATE
    pos = np.zeros((3, t.size, 3))
    pos[:, :, 2] = 1.0
    pos[0, :, 0] = 2.0 * t  # 2 m/s > 1.73
    pos[1, :, 2] = 1.0 - 0.5 * GRAVITY * t**2  # free fall: thrust 0 < 0.3 g, |a| = g > 7
    pos[2, :, 0] = 3.0
    pos[2, :, 2] = 1.0 + 1.5 * t  # rises through the 3 m ceiling at t = 4/3 s, ends at 4 m
    report = certify(_trajectories(pos), _config(3))
    kinds = {(v.kind, v.drones) for v in report.violations}
    assert ("speed", (0,)) in kinds
    assert ("thrust", (1,)) in kinds and ("acceleration", (1,)) in kinds
    assert ("arena", (2,)) in kinds
    assert report.max_speed_mps > 19.0  # the falling drone, g · 2 s
    assert report.min_thrust_mps2 == pytest.approx(0.0, abs=1e-6)
    # Worst overshoot: the falling drone below the 0.1 m floor (the climber is 1 m over the ceiling).
    assert report.arena_overshoot_m == pytest.approx(0.1 - pos[1, -1, 2], abs=1e-9)
    arena = next(v for v in report.violations if v.kind == "arena" and v.drones == (2,))
    assert arena.t_start == pytest.approx((3.0 - 1.0) / 1.5, abs=0.011)


def test_velocities_that_contradict_the_positions_do_not_pass():
    t = np.arange(101) / RATE
    pos = np.zeros((1, t.size, 3))
    pos[0, :, 0] = 3.0 * t
    pos[0, :, 2] = 1.0
    lying = dataclasses.replace(_trajectories(pos), vel=np.zeros_like(pos), acc=np.zeros_like(pos))
    report = certify(lying, _config(1))
    assert not report.safe
    assert report.max_speed_mps == pytest.approx(3.0)


def test_waypoints_and_deviation_against_the_reference():
    t = np.arange(201) / RATE
    pos = np.zeros((1, t.size, 3))
    pos[0, :, 2] = 1.0
    pos[0, :, 0] = 0.5 * t
    reference = Reference(
        rate_hz=8.0, t=np.arange(17) / 8.0, pos=np.tile([0.0, 0.0, 1.0], (1, 17, 1)), vel=np.zeros((1, 17, 3)),
        waypoint_times=np.array([1.0, 2.0]), waypoint_pos=np.array([[[0.5, 0, 1.0], [0.5, 0, 1.0]]]),
        waypoint_mask=np.array([[True, True]]), waypoint_beats=np.array([4, 8]))
    report = certify(_trajectories(pos), _config(1), reference)
    assert report.max_waypoint_error_m == pytest.approx(0.5)
    misses = [v for v in report.violations if v.kind == "waypoint"]
    assert [(v.t_start, round(v.value, 6)) for v in misses] == [(2.0, 0.5)]
    assert "beat 8" in misses[0].message
    assert report.mean_deviation_m == pytest.approx(np.mean(0.5 * np.arange(17) / 8.0))
    # Two verdicts: a missed beat is not a danger; the show is safe to fly but off the beat.
    assert report.safe and not report.on_beat and not report.certified
    assert report.counts == {"waypoint": 1} and report.beat_misses == tuple(misses)
    assert report.verdict() == "SAFE, 1 beat missed"


def test_old_certificates_keep_their_strict_verdict():
    """A certificate written before the two verdicts: its 'safe' covered the beats too."""
    old = {"safe": False, "sample_rate_hz": 100.0, "min_scaled_distance": 2.0, "min_distance_m": 1.0,
           "max_speed_mps": 0.5, "max_acceleration_mps2": 1.0, "min_thrust_mps2": 9.0,
           "max_thrust_mps2": 10.0, "arena_overshoot_m": 0.0, "max_waypoint_error_m": 0.5,
           "mean_deviation_m": 0.1, "violation_count": 1,
           "violations": [{"kind": "waypoint", "drones": [0], "t_start": 2.0, "t_end": 2.0,
                           "value": 0.5, "limit": 0.1, "message": "drone 0 misses beat 8"}]}
    report = SafetyReport.from_dict(old)
    assert not report.safe and not report.on_beat and report.counts == {"waypoint": 1}


def test_coarse_trajectories_are_resampled_to_100_hz():
    t = np.arange(21) / 10.0
    pos = np.zeros((2, t.size, 3))
    pos[:, :, 2] = 1.0
    pos[1, :, 0] = 0.6 + 0.1 * t
    report = certify(_trajectories(pos, rate=10.0), _config(2))
    assert report.sample_rate_hz == pytest.approx(100.0)
    assert report.min_scaled_distance == pytest.approx(1.2, abs=1e-9)
    assert report.safe


def test_sweep_finds_the_same_closest_pair_as_brute_force():
    rng = np.random.default_rng(7)
    pos = rng.uniform(-2, 2, size=(40, 30, 3))
    scale = np.array([0.5, 0.5, 1.2])
    best, at, close = _pair_sweep(pos, scale, 1.0)
    diff = (pos[:, None] - pos[None, :]) / scale
    dist = np.linalg.norm(diff, axis=-1)
    dist[np.arange(40), np.arange(40)] = np.inf
    assert best == pytest.approx(dist.min())
    i, j, k = at
    assert dist[i, j, k] == pytest.approx(best)
    i_upper, j_upper = np.triu_indices(40, 1)
    assert len(close) == int(np.sum(dist[i_upper, j_upper] < 1.0))


def test_violation_list_is_capped_but_all_are_counted():
    t = np.arange(101) / RATE
    n = 60
    pos = np.zeros((n, t.size, 3))
    pos[:, :, 0] = np.arange(n)[:, None] * 2.0 - 50
    pos[:, :, 2] = 1.0 + 0 * t
    pos[:, :, 1] = 3.0 * t  # every drone too fast
    config = SwarmConfig(positions=pos[:, 0], arena=Arena((-60.0, -5.0, 0.1), (70.0, 5.0, 3.0)))
    report = certify(_trajectories(pos), config)
    assert report.violation_count == n
    assert len(report.violations) < n
    assert report.to_dict()["violation_count"] == n


def test_mismatched_shapes_are_a_clear_error():
    pos = np.zeros((2, 10, 3))
    with pytest.raises(SafetyInputError, match="3 drones"):
        certify(_trajectories(pos), _config(3))
