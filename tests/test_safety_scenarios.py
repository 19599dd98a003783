"""Scenario tests: the real filter on crossing, dense and impossible scenes, each judged by the
independent certificate (never by the solver's own flags)."""


import numpy as np
import pytest

from swarmgpt.config import Arena, SwarmConfig, arena_for
from swarmgpt.errors import ConfigError
from swarmgpt.motion.types import Reference
from swarmgpt.safety import SafetyInputError, Trajectories, certify, filter_reference
from swarmgpt.safety import scenes


def _config(start, arena=None):
    return SwarmConfig(positions=np.asarray(start, dtype=float), arena=arena or arena_for(np.asarray(start)))


def _filter_and_certify(reference, config):
    trajectories = filter_reference(reference, config)
    return trajectories, certify(trajectories, config, reference)


def _assert_certified(report):
    assert report.safe, [v.message for v in report.violations]
    assert report.violation_count == 0
    assert report.min_scaled_distance >= 1.0
    assert report.max_waypoint_error_m <= 0.1


def test_head_on_pair_swerves_and_is_certified():
    start = np.array([[-1.5, 0.0, 1.0], [1.5, 0.0, 1.0]])
    reference = scenes.reference_from_waypoints(
        np.array([0.0, 1.0, 5.0, 7.0]), np.stack([start, start, start[::-1], start[::-1]], axis=1))
    calls = []
    trajectories = filter_reference(reference, _config(start), progress=lambda k, n: calls.append((k, n)))
    report = certify(trajectories, _config(start), reference)
    _assert_certified(report)
    # The reference itself drives them through each other: the filter made the difference.
    raw = certify_reference_as_flown(reference, _config(start))
    assert not raw.safe and raw.min_scaled_distance < 0.1
    # They passed side by side, not through or over each other: where their x meet, the sideways
    # gap alone keeps the envelope (0.25 m between centres).
    gap = trajectories.pos[0] - trajectories.pos[1]
    crossing = np.argmin(np.abs(gap[:, 0]))
    assert abs(gap[crossing, 1]) >= 2 * _config(start).radii[1]
    # Output contract: dense C² samples at ≥ 100 Hz, control-rate references, per-step stats.
    S = reference.t.size
    assert trajectories.rate_hz >= 100 and trajectories.t[-1] == pytest.approx(reference.duration)
    assert trajectories.ref_pos.shape == (2, S, 3) and trajectories.iterations.shape == (S, 2)
    assert np.abs(np.diff(trajectories.acc, axis=1)).max() < 0.5  # no acceleration jumps
    assert calls[-1] == (S, S) and len(calls) == S
    assert trajectories.converged.mean() > 0.95


def certify_reference_as_flown(reference: Reference, config):
    """The certificate applied to the unfiltered reference (linear interpolation to 100 Hz)."""
    t = np.linspace(0, reference.duration, int(reference.duration * 100) + 1)
    pos = np.stack([np.stack([np.interp(t, reference.t, reference.pos[n, :, a]) for a in range(3)], -1)
                    for n in range(reference.n_drones)])
    vel = np.gradient(pos, t, axis=1)
    acc = np.gradient(vel, t, axis=1)
    empty = np.zeros((1, reference.n_drones))
    return certify(Trajectories(100.0, t, pos, vel, acc, 8.0, pos[:, :1], vel[:, :1], empty.astype(int),
                                empty.astype(bool), empty, empty.astype(int)), config, reference)


@pytest.mark.parametrize("n, radius, move_time", [(6, 1.5, 6.0), (10, 2.0, 10.0)])
def test_antipodal_swap_is_certified(n, radius, move_time):
    reference = scenes.antipodal_swap(n, radius, 1.2, move_time)
    _, report = _filter_and_certify(reference, _config(reference.pos[:, 0]))
    _assert_certified(report)
    assert certify_reference_as_flown(reference, _config(reference.pos[:, 0])).min_scaled_distance < 0.1


def test_rotating_grid_of_50_is_certified_and_barely_changed():
    reference = scenes.rotating_grid(50, 0.7, 1.2, turns=0.5, duration=10.0)
    trajectories, report = _filter_and_certify(reference, _config(reference.pos[:, 0]))
    _assert_certified(report)
    # A rigid rotation is already safe: the filter should leave it almost untouched.
    assert report.mean_deviation_m < 0.05
    assert trajectories.converged.mean() > 0.99


def _assert_only_named_beat_misses(reference, trajectories, report):
    """Never wrong: the drones stay apart and within every limit; what is left are late beats,
    each named (drone, beat, time) and missed by exactly what was flown."""
    assert report.min_scaled_distance >= 1.0
    assert {v.kind for v in report.violations} <= {"waypoint"}, [v.message for v in report.violations]
    assert report.violation_count == len(report.violations)
    for miss in report.violations:
        (drone,) = miss.drones
        beat = int(np.flatnonzero(np.isclose(reference.waypoint_times, miss.t_start))[0])
        assert reference.waypoint_mask[drone, beat] and miss.t_end == miss.t_start
        assert f"drone {drone} misses beat {beat} at {miss.t_start:.2f} s" in miss.message
        flown = trajectories.pos[drone, int(round(miss.t_start * trajectories.rate_hz))]
        assert np.linalg.norm(flown - reference.waypoint_pos[drone, beat]) == pytest.approx(miss.value, abs=1e-6)
        assert miss.value > 0.1


#: The largest beat miss a dense crossing may show. Here every one below is certified (and
#: bench/crossings.py certifies 32 of 32 random plans and 4 of 4 tight swaps), but the outcome of
#: a crowded crossing is chaotic in float round-off: with the references perturbed by 1e-9 m,
#: 38 of 40 runs were certified and the other two missed one beat by 12 cm. So a different CPU
#: or XLA build may see such a near miss; the 2–3 m misses of a drone stuck behind others (the
#: filter before its iteration cap was raised) must not come back.
NEAR_MISS_M = 0.3


def _assert_certified_or_nearly(reference):
    trajectories, report = _filter_and_certify(reference, _config(reference.pos[:, 0]))
    _assert_only_named_beat_misses(reference, trajectories, report)
    assert report.max_waypoint_error_m <= NEAR_MISS_M, [v.message for v in report.violations]
    assert trajectories.converged.mean() > 0.97


#: Random 20-drone waypoint plans with 6 s moves (the harder of the two move times that
#: bench/crossings.py runs; it runs seeds 0–15 at 6 s and 8 s).
RANDOM_PLAN_SEEDS = (0, 1, 2, 3, 4, 5)


@pytest.mark.slow
@pytest.mark.parametrize("seed", RANDOM_PLAN_SEEDS)
def test_random_waypoint_plan_for_20_drones_is_certified_or_nearly(seed):
    _assert_certified_or_nearly(
        scenes.shuffled_slots(20, n_moves=3, spacing=0.9, height=1.0, move_time=6.0, hold=1.0, seed=seed))


#: Tight antipodal swaps: drones, diameter (m), move time (s). Six across 3 m in 4 s and ten
#: across 4 m in 5 s need ~1.4–1.5 m/s on the straight line, before any detour.
TIGHT_SWAPS = ((6, 3.0, 4.0), (10, 4.0, 5.0), (10, 4.0, 6.0), (10, 4.0, 8.0))


@pytest.mark.slow
@pytest.mark.parametrize("n, diameter, move_time", TIGHT_SWAPS)
def test_tight_antipodal_swap_is_certified_or_nearly(n, diameter, move_time):
    _assert_certified_or_nearly(scenes.antipodal_swap(n, diameter / 2, 1.2, move_time))


def test_transition_between_two_formations_is_certified():
    start = scenes.grid(20, 0.8, 1.2)
    reference = scenes.transition(start, scenes.circle(20, 2.5, 1.2), move_time=6.0)
    _, report = _filter_and_certify(reference, _config(start))
    _assert_certified(report)


def test_everyone_to_one_point_is_reported_unsafe_with_every_miss_named():
    start = scenes.grid(8, 0.8, 1.2)
    reference = scenes.transition(start, np.tile([0.0, 0.0, 1.2], (8, 1)), move_time=4.0)
    config = _config(start)
    trajectories, report = _filter_and_certify(reference, config)
    # Safe to fly (kept apart, within every limit) but not on the beat: never certified.
    assert report.safe and not report.on_beat and not report.certified
    assert not trajectories.converged.all() or trajectories.fallback.max() > 0
    # It kept them apart and says who missed the point, when, and by how much.
    _assert_only_named_beat_misses(reference, trajectories, report)
    # Eight drones cannot share a point: at most one of them gets there.
    assert len({v.drones[0] for v in report.violations}) >= 7


def test_start_outside_the_arena_is_refused_with_a_clear_error():
    start = np.array([[0.0, 0.0, 1.0], [9.0, 0.0, 1.0]])
    config = SwarmConfig(positions=start, arena=Arena((-3.0, -3.0, 0.1), (3.0, 3.0, 2.5)))
    reference = scenes.reference_from_waypoints(np.array([0.0, 2.0]), np.stack([start, start], axis=1))
    with pytest.raises(ConfigError, match="drone 1 starts at .* outside the arena"):
        filter_reference(reference, config)


def test_a_control_rate_the_model_was_not_identified_at_is_refused():
    start = scenes.grid(2, 0.8, 1.0)
    config = _config(start)
    config = config.with_filter(rate_hz=10.0)
    reference = scenes.reference_from_waypoints(np.array([0.0, 2.0]), np.stack([start, start], axis=1))
    with pytest.raises(ConfigError, match="rate_hz = 10.0.*8 Hz"):
        filter_reference(reference, config)


def test_reference_for_another_swarm_is_refused():
    start = scenes.grid(3, 0.8, 1.0)
    reference = scenes.reference_from_waypoints(np.array([0.0, 2.0]), np.stack([start, start], axis=1))
    with pytest.raises(SafetyInputError, match="expected \\(4, T, 3\\)"):
        filter_reference(reference, _config(scenes.grid(4, 0.8, 1.0)))


#: The tests below put the drones' own solves under stress (starved, crowded): the crossing is not
#: spread out beforehand, which would take the stress away (tests/test_safety_spread.py).
UNSPREAD = {"spread_crossings": False}


def _starved_crossing(iterations):
    """8 drones crossing through the centre of a 1.4 m circle at a small envelope, with only
    ``iterations`` per attempt: most solves cannot meet their beats and end on a fallback."""
    reference = scenes.antipodal_swap(8, 0.7, 1.2, 3.0)
    start = reference.pos[:, 0]
    config = SwarmConfig(positions=start, arena=arena_for(np.concatenate([start, reference.waypoint_pos.reshape(-1, 3)])),
                         radii=(0.075, 0.075, 0.18)).with_filter(max_iterations=iterations, **UNSPREAD)
    return _filter_and_certify(reference, config)


@pytest.mark.parametrize("iterations", [20, 40, 60, 80, 100])
def test_a_solve_starved_of_iterations_makes_drones_late_never_unsafe(iterations):
    """A plan is committed only if it keeps every limit where it is about to be flown, else the
    drone keeps its previous plan (which the other drones planned around), so the show comes out
    late with every pair apart and every limit kept. (Committing the best unconverged attempt
    instead, as before, collided at 60 iterations: minimum scaled distance 0.83. With fallbacks
    started from ρ = 1, not filter.FALLBACK_RHO_START, the kept plans sped to 1.759 m/s at 60.)"""
    from swarmgpt.safety.filter import KEPT_PREVIOUS

    trajectories, report = _starved_crossing(iterations)
    assert (trajectories.fallback > 0).mean() > 0.2 and not trajectories.converged.all()
    assert (trajectories.fallback == KEPT_PREVIOUS).any()
    assert report.min_scaled_distance >= 1.0
    assert report.safe, (report.counts, report.max_speed_mps)
    # Late, and the certificate says so: the beats it missed are named.
    assert not report.on_beat and set(report.counts) == {"waypoint"}, report.counts



@pytest.mark.parametrize("drones, iterations", [(12, 20), (12, 60), (16, 20), (16, 40)])
def test_a_crossing_through_one_point_starved_of_iterations_never_breaks_a_limit(drones, iterations):
    """12 or 16 drones swap through the centre of a 3 m circle at 0.25 m side by side, with too
    few iterations for most solves: no plan is flown whose backup (follow it, then stop) could
    not be shown clear of every other drone's, so the show comes out late, never unsafe. (Before
    backups, dff7ce4: NOT SAFE in all four, collisions down to 0.251 and speeds up to 1.954 m/s.)"""
    from swarmgpt.safety.filter import BRAKING

    reference = scenes.antipodal_swap(drones, 1.5, 1.2, 4.0)
    start = reference.pos[:, 0]
    config = SwarmConfig(positions=start, arena=arena_for(np.concatenate([start, reference.waypoint_pos.reshape(-1, 3)])),
                         radii=(0.125, 0.125, 0.3)).with_filter(max_iterations=iterations, **UNSPREAD)
    trajectories, report = _filter_and_certify(reference, config)
    assert (trajectories.fallback == BRAKING).any()
    assert report.safe, report.verdict()
    assert report.min_scaled_distance >= 1.0 and report.max_speed_mps <= 1.73
    assert not report.on_beat and set(report.counts) == {"waypoint"}, report.counts


#: Half the way across the 12-drone crossing: a drone deadlocked at the centre would miss its
#: side by this much (measured, budgets 540 to 660: at most 0.99 m).
MAX_CROWD_MISS_M = 1.5


@pytest.mark.parametrize("slots", [3, 4])
def test_a_crowd_larger_than_the_neighbour_slots_is_safe(slots):
    """12 drones through one point with 3 or 4 neighbour slots: half the solves have more near
    drones before them than slots, so a drone may not constrain the one it is about to pass.
    Its plan is checked against every drone on the rows it commits, and solved again with the
    ones it came too near of in its first slots. (Without that second solve, filter.MAX_SOLVES = 1:
    8 collisions and a minimum scaled distance of 0.712 with 3 slots, 1 collision at 0.961 with
    4; with it, 1.056 and 1.074.)

    The crossing's reference peaks at 1.875 m/s, over the 1.73 m/s limit, and such a crowd is
    chaotic (a different rounding or iteration budget changes which drone gives way), so the
    promise is the issue's for a reference faster than the limit, at three nearby budgets: safe
    every time, with at most named late beats, and no drone stuck short of its side
    (MAX_CROWD_MISS_M). (On the beat in 3 to 7 of 10 draws at budgets 540 to 660, by the
    machine and the rounding: the lateness of dense crowds is an open problem.)"""
    reference = scenes.antipodal_swap(12, 1.5, 1.2, 3.0)
    start = reference.pos[:, 0]
    for budget in (570, 600, 630):
        config = SwarmConfig(positions=start,
                             arena=arena_for(np.concatenate([start, reference.waypoint_pos.reshape(-1, 3)])),
                             radii=(0.125, 0.125, 0.3)).with_filter(max_neighbours=slots, max_iterations=budget,
                                                                   **UNSPREAD)
        trajectories, report = _filter_and_certify(reference, config)
        assert trajectories.crowded.mean() > 0.4
        assert report.safe, [v.message for v in report.violations]
        assert report.min_scaled_distance >= 1.0 and report.max_speed_mps <= 1.73
        assert set(report.counts) <= {"waypoint"}, report.counts
        assert report.max_waypoint_error_m <= MAX_CROWD_MISS_M, (budget, report.verdict())
