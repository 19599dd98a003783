"""The brief (words -> measurable targets), the design measures, the music's default energy,
and the design loop checked against them."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from swarmgpt.choreo import design, refine
from swarmgpt.choreo.brief import holds, make_brief, music_energy, read_request, resolve_scope, ScopeSpec, target_speed
from swarmgpt.choreo.measures import measure, measure_reference, rank_correlation
from swarmgpt.config import config_from_dict, load_config
from swarmgpt.motion import REGISTRY, render
from swarmgpt.music.energy import PACE_EXPONENT
from swarmgpt.music.types import Section, analysis_from_beats

from choreo_backends import FirstChoiceBackend

PARAPHRASES = json.loads((Path(__file__).parent / "data" / "paraphrases.json").read_text())


def held_out(family: str) -> list:
    every = PARAPHRASES["held_out_every"]
    return [p for k, p in enumerate(PARAPHRASES["families"][family]["phrases"]) if k % every == every - 1]


def hit(family: str, item) -> bool:
    expect = PARAPHRASES["families"][family]["expect"]
    if isinstance(item, str):
        return holds(read_request(item), expect["kind"], expect.get("measure", ""), expect.get("direction", 0))
    if family in ("named_motion", "avoid_motion"):
        text, primitive, scope = item
        return holds(read_request(text), expect["kind"], primitive=primitive, scope=scope)
    if family == "scope":
        text, scope = item
        return holds(read_request(text), "change", scope=scope)
    text, level, scope = item
    return holds(read_request(text), "energy", scope=scope, level=level)


@pytest.mark.parametrize("family", sorted(PARAPHRASES["families"]))
def test_held_out_paraphrases_read_as_their_intent(family):
    phrases = held_out(family)
    assert len(PARAPHRASES["families"][family]["phrases"]) >= 30
    share = np.mean([hit(family, p) for p in phrases])
    assert share >= 0.8, f"{family}: {share:.0%} of {len(phrases)} held-out phrases"


def test_negations_complaints_and_scopes():
    assert holds(read_request("it's too close to the floor"), "change", "height", 1)
    assert holds(read_request("don't go higher"), "change", "height", -1)
    assert holds(read_request("not so fast"), "change", "speed", -1)
    assert holds(read_request("not fast enough"), "change", "speed", 1)
    assert holds(read_request("no spirals in the chorus"), "avoid", primitive="spiral", scope="chorus")
    reading = read_request("A calm, slow opening. In the middle part, fast spirals.")
    assert holds(reading, "energy", scope="opening", level=0.15)
    assert holds(reading, "want", primitive="spiral", scope="middle")
    # a size word before a shape is a change and the shape is still wanted
    for text in ("end with a wide circle", "a big circle at the end"):
        assert holds(read_request(text), "want", primitive="form_circle", scope="ending"), text
    assert holds(read_request("it sits on the floor, lift it"), "change", "height", 1)
    assert holds(read_request("the drones are rushing, relax"), "change", "speed", -1)
    assert holds(read_request("the moves are too large"), "change", "amplitude", -1)
    after = [i for i in read_request("faster after 0:30").intents if i.kind == "change"][0]
    assert after.scope.kind == "after" and after.scope.seconds == (30.0,)


@pytest.mark.parametrize("text", ["", "   ", "asdf qwer zxcv", "plus vite s'il vous plaît", "schneller bitte"])
def test_unreadable_requests_are_said_to_be_unreadable(text):
    assert not read_request(text).readable


def sectioned(bpm: float, energies: list[float], beats_per_section: int = 16):
    n = beats_per_section * len(energies)
    times = 0.5 + np.arange(n) * 60.0 / bpm
    base = analysis_from_beats(times)
    labels = "ABCB"
    sections = tuple(Section(k, float(times[k * beats_per_section]), float(times[min((k + 1) * beats_per_section, n - 1)]),
                             k * beats_per_section, (k + 1) * beats_per_section, e, labels[k % 4])
                     for k, e in enumerate(energies))
    return dataclasses.replace(base, sections=sections,
                               beat_dbfs=np.repeat(energies, beats_per_section).astype(float))


def test_scopes_resolve_to_the_parts_they_name():
    song = sectioned(120, [-26, -14, -20, -14])  # A quiet, B loud (twice), C between
    spans = [(0, 16), (16, 32), (32, 48), (48, 63)]
    labels = ["A", "B", "C", "B"]
    loud = np.array([-26, -14, -20, -14.0])
    assert resolve_scope(ScopeSpec("chorus"), song, spans, labels, loud) == (1, 3)
    assert resolve_scope(ScopeSpec("opening"), song, spans, labels, loud) == (0,)
    assert resolve_scope(ScopeSpec("ending"), song, spans, labels, loud) == (3,)
    assert resolve_scope(ScopeSpec("named", "C"), song, spans, labels, loud) == (2,)
    assert resolve_scope(ScopeSpec("after", seconds=(16.0,)), song, spans, labels, loud) == (2, 3)
    for words, parts in (("faster in the second half", (2, 3)), ("in the first half, slower", (0, 1)),
                         ("higher for the first minute", (0, 1, 2, 3)), ("wider in the last 10 s", (3,))):
        scope = read_request(words).intents[0].scope
        assert resolve_scope(scope, song, spans, labels, loud) == parts, words
    brief = make_brief("faster after 10:00", song, spans, labels, 1.73, refining=True)
    assert not brief.targets and "names no part" in brief.notes[0]


def test_a_speed_beyond_the_limit_is_answered_with_the_limit():
    song = sectioned(120, [-20, -20])
    brief = make_brief("fly at 10 m/s", song, [(0, 16), (16, 31)], ["A", "B"], 1.73, refining=False)
    assert any("beyond the limit of 1.73 m/s" in note for note in brief.notes)


def test_measures_tell_turning_from_climbing():
    config = load_config(drones=9)
    start = np.asarray(config.positions, dtype=float)
    t = np.linspace(0.0, 4.0, 65)
    for name, params, circling in (("rotate", {"angle_deg": 180, "axis": "z"}, 1.0),
                                   ("move_z", {"dz_m": 0.5}, 0.0)):
        path = REGISTRY[name].plan(start, 4.0, params, config)
        pos, vel, _ = path.derivatives(t)
        m = measure(pos, vel)
        assert m.circling == pytest.approx(circling, abs=0.02)
        assert m.moving >= 8 / 9 and m.mean_speed > 0.05  # the centre drone of a turn stays put
    assert measure(pos, vel).mean_height == pytest.approx(start[:, 2].mean() + 0.25, abs=0.02)
    assert rank_correlation([1, 2, 3], [2, 4, 9]) == pytest.approx(1.0)


def test_music_energy_follows_loudness_and_tempo():
    spans = [(0, 16), (16, 32)]
    # a part 4.5 dB louder flies faster as a power of its larger RMS amplitude: 1.96x
    ratio = 10 ** (PACE_EXPONENT * 4.5 / 20)
    assert 1.5 <= ratio <= 2.0
    quiet_loud = music_energy(sectioned(120, [-24.0, -19.5]), spans, 1.73)
    speeds = [target_speed(e, 1.73) for e in quiet_loud]
    assert speeds[1] / speeds[0] == pytest.approx(ratio, rel=0.02)
    # a very quiet intro does not lift the parts after it (the old min-max scale did)
    intro = music_energy(sectioned(120, [-32.0, -24.0, -19.5]), [(0, 16), (16, 32), (32, 47)], 1.73)
    speeds = [target_speed(e, 1.73) for e in intro]
    assert speeds[2] / speeds[1] == pytest.approx(ratio, rel=0.02) and speeds[0] < speeds[1] / 2
    slow = music_energy(sectioned(70, [-24, -24]), spans, 1.73)
    fast = music_energy(sectioned(140, [-12, -12]), spans, 1.73)
    assert fast.mean() > slow.mean() + 0.3
    assert target_speed(fast.mean(), 1.73) >= 2 * target_speed(slow.mean(), 1.73)


@pytest.fixture(scope="module")
def four():
    return config_from_dict({"swarm": {"positions": [[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 1]]}})


def test_a_calm_opening_and_explosive_chorus_are_designed_as_asked(four):
    song = sectioned(120, [-24, -12, -20, -12])
    result = design(song, four, "a calm opening, an explosive chorus with spirals", FirstChoiceBackend())
    parts = result.brief["parts"]
    speeds = {p["beats"]: p["measures"]["mean_speed"] for p in parts}
    assert speeds["16-32"] >= 2 * speeds["0-16"]
    assert any(p.startswith("spiral") for p in parts[1]["primitives"])
    assert all(t["ok"] for t in result.brief["targets"]), [(t["asked"], t["got"]) for t in result.brief["targets"]]
    assert "Read from the words" in result.brief["reading"] and "calm" in result.brief["reading"]


def test_a_refinement_moves_what_was_asked_and_keeps_the_rest(four):
    song = sectioned(120, [-24, -12, -20, -12])
    backend = FirstChoiceBackend()
    first = design(song, four, "a show", backend)
    before = render(first.choreography, song, four)
    result = refine(first.session, "faster in section C", backend)
    assert result.changed and result.version == 1
    (target,) = result.brief["targets"]
    assert target["name"] == "speed" and target["ok"] and target["after"] >= 1.15 * target["before"]
    # Parts before the named one are identical; the words named section C only.
    kept = [u for u in result.brief["unchanged_parts"] if u["beats"] in ("0-16", "16-32")]
    assert kept and all(u["identical"] for u in kept)
    after = render(result.choreography, song, four)
    spans = [(0, 16), (16, 32)]
    for a, b in zip(measure_reference(before, song.beat_times, spans), measure_reference(after, song.beat_times, spans)):
        assert a.to_dict() == pytest.approx(b.to_dict(), abs=1e-6)


def test_a_refinement_that_reads_nothing_changes_nothing(four):
    song = sectioned(120, [-24, -12])
    first = design(song, four, "a show", FirstChoiceBackend())
    backend = FirstChoiceBackend()
    result = refine(first.session, "asdf qwer", backend)
    assert not result.changed and result.version == 0 and len(first.session.versions) == 1
    assert not backend.requests  # the model was not asked
    assert "could not read" in result.brief["reading"]


def test_options_are_screened_on_a_fixed_number_of_drones():
    from swarmgpt.choreo.levels import SCREEN_DRONES, screened

    rng = np.random.default_rng(0)
    pos = rng.normal(size=(200, 9, 3))
    pos[17, -1] += 50.0  # travels farthest: always screened
    picked = screened(pos)
    assert picked.size <= SCREEN_DRONES and 17 in picked
    assert screened(pos[:10]).tolist() == list(range(10))


def test_a_first_design_is_offered_only_options_near_its_target_speed():
    from swarmgpt.choreo.brief import Goal, target_speed
    from swarmgpt.choreo.check import TRACK, choose
    from swarmgpt.choreo.levels import Option
    from swarmgpt.choreo.measures import Measures

    def option(name, speed):
        return Option(name, {}, Measures(speed, 2 * speed, 1.0, 1.0, 0.5, 1.0, 1.0), np.zeros((2, 3)))

    goal = Goal(energy=0.6)
    target = target_speed(0.6, 1.73)
    speeds = {"rotate": 1.0, "spiral": 1.1, "helix": 0.9, "wave": 1.35, "zig_zag": 0.75}  # x target
    options = [option(name, factor * target) for name, factor in speeds.items()]
    kinds = {name: "motion" for name in speeds}
    offered, fits = choose(options, kinds, goal, None, 1.73, (), ())
    assert fits and {o.primitive for o in offered} == {"rotate", "spiral", "helix"}  # within 1.15x
    assert all(abs(np.log((o.measures.mean_speed + 0.02) / (target + 0.02))) <= np.log(TRACK) for o in offered)
    # fewer than two primitives near the target: the two nearest, whatever their distance
    offered, fits = choose(options[3:], kinds, goal, None, 1.73, (), ())
    assert fits and [o.primitive for o in offered] == ["zig_zag", "wave"]
    # only a recent primitive is fast enough: variety gives way to the music's energy
    options = [option("form_layers", 0.4 * target), option("wave", 0.85 * target), option("rotate", 0.3 * target)]
    kinds = {"form_layers": "formation", "wave": "motion", "rotate": "motion"}
    offered, fits = choose(options, kinds, goal, None, 1.73, (), ("wave",))
    assert fits and [o.primitive for o in offered] == ["wave"]
    offered, _ = choose(options + [option("helix", 0.9 * target)], {**kinds, "helix": "motion"}, goal, None,
                        1.73, (), ("wave",))
    assert [o.primitive for o in offered][0] == "helix"  # a fresh one that fits comes first


def test_a_neutral_design_flies_its_parts_in_the_order_of_their_loudness(four):
    loudness = [-26.0, -21.5, -17.0, -23.5]
    song = sectioned(120, loudness)
    result = design(song, four, "Design a drone show that fits this music.", FirstChoiceBackend())
    speeds = [p["measures"]["mean_speed"] for p in result.brief["parts"]]
    assert [p["beats"] for p in result.brief["parts"]] == ["0-16", "16-32", "32-48", "48-63"]
    assert np.argsort(speeds).tolist() == np.argsort(loudness).tolist(), speeds
    # 4.5 dB apart (beats 0-16 and 16-32, 16-32 and 32-48): about 1.96x as fast
    assert 1.5 <= speeds[1] / speeds[0] <= 2.6 and 1.5 <= speeds[2] / speeds[1] <= 2.6, speeds


LATER = json.loads((Path(__file__).parent / "data" / "paraphrases_written_later.json").read_text())


@pytest.mark.parametrize("name", sorted(LATER["sets"]))
def test_paraphrases_written_later_read_as_their_intent(name):
    items = [(family, text) for family, texts in LATER["sets"][name].items() for text in texts]
    missed = [text for family, text in items if not hit(family, text)]
    assert len(missed) <= 0.05 * len(items), missed


@pytest.mark.parametrize("text, measure, direction", [
    ("boost the altitude", "height", 1), ("halve the tempo", "speed", -1), ("curb the spacing", "spread", -1),
    ("plenty of rotations", "circling", 1), ("enough with the repetition", "variety", 1),
    ("the velocity is too much", "speed", -1), ("it lacks momentum", "speed", 1),
    ("don't add more spins", "circling", -1), ("don't spin so much", "circling", -1),
])
def test_a_raising_or_lowering_word_composes_with_any_measure_noun(text, measure, direction):
    assert holds(read_request(text), "change", measure, direction), read_request(text).intents


def test_spinning_asked_or_refused_in_a_first_design_is_a_motion_of_that_part():
    song = sectioned(120, [-26, -14, -20, -14])
    spans, labels = [(0, 16), (16, 32), (32, 48), (48, 63)], ["A", "B", "C", "B"]
    spin = make_brief("during the refrain, let them spin", song, spans, labels, 1.73, refining=False)
    assert [bool(goal.want) for goal in spin.goals] == [False, True, False, True]
    assert all("rotate" in goal.want[0] for goal in spin.goals if goal.want)
    calm = make_brief("avoid spinning at the start", song, spans, labels, 1.73, refining=False)
    assert [("rotate" in goal.avoid) for goal in calm.goals] == [True, False, False, False]


@pytest.mark.parametrize("text, level, scope", [
    ("a thunderous chorus", 1.0, "chorus"), ("frenetic in the middle", 1.0, "middle"),
    ("a relaxing intro", 0.15, "opening"), ("a tender opening", 0.15, "opening"),
    ("a cheerful verse", 0.75, "verse"), ("a punchy chorus", 1.0, "chorus"),
])
def test_a_first_design_reads_the_mood_words_as_energy(text, level, scope):
    assert holds(read_request(text), "energy", scope=scope, level=level), read_request(text).intents


def test_scoped_changes_scopes_moods_and_motions_written_later():
    changes = [holds(read_request(t), "change", m, d, scope=s) for t, m, d, s in LATER["scoped_changes"]]
    scopes = [holds(read_request(t), "change", scope=s) for t, s in LATER["scopes"]]
    moods = [holds(read_request(t), "energy", scope=s, level=level) for t, level, s in LATER["moods"]]
    motions = [holds(read_request(t), kind, primitive=p, scope=s)
               for kind, items in LATER["motions"].items() for t, p, s in items]
    assert min(np.mean(changes), np.mean(scopes), np.mean(moods), np.mean(motions)) >= 0.9
