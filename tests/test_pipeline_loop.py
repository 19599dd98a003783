"""The closed loop after the certificate: findings back to the model in words, with numbers."""

import numpy as np

from swarmgpt import pipeline
from swarmgpt.config import load_config
from swarmgpt.motion import parse_choreography
from swarmgpt.music.types import analysis_from_beats
from swarmgpt.safety.types import SafetyReport, Violation


def _report(*violations):
    return SafetyReport(safe=False, sample_rate_hz=100.0, min_scaled_distance=0.7, min_distance_m=0.2,
                        max_speed_mps=1.0, max_acceleration_mps2=1.0, min_thrust_mps2=9.0,
                        max_thrust_mps2=10.0, arena_overshoot_m=0.0, max_waypoint_error_m=0.0,
                        mean_deviation_m=0.0, violations=violations, violation_count=len(violations))


def test_the_findings_become_a_request_with_their_numbers_and_times():
    analysis = analysis_from_beats(np.arange(40) * 0.5, duration=20.0)
    close = Violation("collision", (3, 5), 8.2, 8.6, 0.71, 1.0,
                      "drones 3 and 5 inside each other's envelope from 8.20 s to 8.60 s (scaled distance 0.710 < 1)")
    late = Violation("waypoint", (7,), 10.0, 10.0, 0.4, 0.1, "drone 7 misses beat 20 at 10.00 s by 0.400 m > 0.1 m")
    request = pipeline.safety_request(_report(late, close), analysis)
    assert request.startswith("Make it slower, with smaller motions, between 6.2 s and 11.0 s")
    assert close.message in request and late.message in request
    # Take-off and landing are the motion stage's: nothing for the choreographer to change.
    take_off = Violation("collision", (1, 2), -2.0, -1.8, 0.9, 1.0, "during the take-off")
    assert pipeline.safety_request(_report(take_off), analysis) is None


def test_a_certified_design_is_not_sent_back():
    config = load_config(drones=4)
    analysis = analysis_from_beats(np.arange(24) * 0.5, duration=12.0)
    choreography = parse_choreography({"actions": [
        {"primitive": "rotate", "drones": "all", "start_beat": 0, "end_beat": 16, "params": {"angle_deg": 45}}]},
        analysis, config)

    def never(request):
        raise AssertionError(f"asked the model although the show was certified: {request}")

    design = pipeline._Design(choreography, "design: test", redesign=never)
    version, kept = pipeline._certified(1, design, analysis, config, pipeline._silent, {})
    assert version.report.certified and kept is design and version.repairs == ()
