"""The choreographer without a language model: schemas, prompts, parts, the feedback on crafted
broken answers (fed by ScriptedBackend), sessions, and backend errors that need no server."""

from __future__ import annotations

import dataclasses
import json

import jsonschema
import numpy as np
import pytest
from llama_cpp.llama_grammar import LlamaGrammar

from swarmgpt.choreo import (DesignFailed, DesignSession, LLMError, LocalBackend, OpenAIBackend,
                             ScriptedBackend, backend_from_spec, design, refine)
from swarmgpt.choreo import feedback, prompt
from swarmgpt.choreo.backends import extract_json_text
from swarmgpt.choreo.designer import DECISION_PART_BEATS, _Composer
from swarmgpt.choreo.levels import decision_primitives, part_options
from swarmgpt.choreo.parts import analysis_until, grid_step, plan_parts
from swarmgpt.choreo.schema import actions_schema, decision_schema, waypoints_schema
from swarmgpt.config import config_from_dict, load_config
from swarmgpt.errors import ChoreographyError, SwarmGPTError
from swarmgpt.motion import REGISTRY, parse_choreography
from swarmgpt.motion.path import path_limits
from swarmgpt.motion.timeline import flown_path
from swarmgpt.music.types import Section, analysis_from_beats

from choreo_backends import FirstChoiceBackend


def sectioned(n_beats: int, bpm: float, energies: list[float]):
    """A synthetic song of equal sections with the given loudness (dBFS)."""
    times = np.arange(n_beats) * 60.0 / bpm + 0.5
    base = analysis_from_beats(times)
    size = n_beats // len(energies)
    sections = tuple(
        Section(k, float(times[k * size]), float(times[min((k + 1) * size, n_beats - 1)]), k * size,
                n_beats if k == len(energies) - 1 else (k + 1) * size, e, "ABCD"[k % 4])
        for k, e in enumerate(energies))
    return dataclasses.replace(base, sections=sections,
                               beat_dbfs=np.repeat(energies, size)[:n_beats].astype(float))


@pytest.fixture(scope="module")
def song():
    """Nine beats, 0.5 s apart: one part, grid every 2 beats (0, 2, 4, 6, 8)."""
    return analysis_from_beats(np.arange(9) * 0.5)


@pytest.fixture(scope="module")
def trio():
    return config_from_dict({"swarm": {"positions": [[0, 0, 1], [1, 0, 1], [2, 0, 1]]}})


def action(primitive="rotate", start=0, end=8, drones="all", params=None, **values):
    """An action; by default a quarter turn, ``values`` overriding its parameters."""
    if params is None:
        params = {"angle_deg": 90, "axis": "z"} | values
    return {"primitive": primitive, "drones": drones, "start_beat": start, "end_beat": end,
            "params": params}


def answer(*actions) -> str:
    return json.dumps({"reading": "calm, major; one turn", "actions": list(actions)})


GOOD = answer(action())
WAYPOINTS_GOOD = {"reading": "still", "waypoints": [
    {"beat": b, "positions": [[0, 0, 100], [100, 0, 100], [200, 0, 100]]} for b in (2, 4, 6, 8)]}


def feedback_for(bad: str, song, config, modality="primitives") -> str:
    """The correction message the loop sends back for one crafted answer."""
    backend = ScriptedBackend([bad, GOOD if modality == "primitives" else json.dumps(WAYPOINTS_GOOD)])
    result = design(song, config, "anything", backend, modality=modality, protocol="actions",
                    max_corrections=1)
    assert result.corrections == 1
    return backend.requests[1][-1]["content"]


def problems_of(text: str) -> list[str]:
    lines = text.splitlines()
    assert lines[-1] == "Answer again with the whole corrected JSON."
    return [line[2:] for line in lines[1:-1]]


# -- parts and grid ------------------------------------------------------------------------
def test_grid_is_coarsened_until_drones_can_follow():
    assert grid_step(np.arange(10) * 0.5) == 2  # 120 BPM: every 2nd beat (1.0 s)
    assert grid_step(np.arange(10) * 0.8) == 1
    assert grid_step(np.arange(10) * 0.2) == 4


def test_parts_follow_sections_join_end_to_start_and_cut_long_sections():
    song = sectioned(160, 120, [-20, -10])  # sections of 80 beats
    parts = plan_parts(song, max_beats=32)
    assert parts[0].start_beat == 0 and parts[-1].end_beat == 159
    for before, after in zip(parts, parts[1:]):
        assert before.end_beat == after.start_beat
        assert after.start_beat % 2 == 0
    assert max(p.end_beat - p.start_beat for p in parts) <= 32
    assert 80 in [p.start_beat for p in parts]  # the section boundary is a part boundary
    assert {p.section for p in parts} == {0, 1}


def test_analysis_until_keeps_the_beats_so_far():
    song = sectioned(40, 120, [-20, -10])
    cut = analysis_until(song, 24)
    assert cut.n_beats == 25 and cut.sections[-1].end_beat == 25 and len(cut.beat_chords) == 25


# -- schemas -------------------------------------------------------------------------------
def test_every_schema_is_valid_and_compiles_to_a_llama_grammar(trio):
    beats = [0, 2, 4, 6, 8]
    offered = sorted({o.primitive for o in part_options(REGISTRY, decision_primitives(REGISTRY), trio.positions, 4.0, trio)})
    assert len(offered) >= 10
    for schema in (actions_schema(REGISTRY, 3, beats), decision_schema(offered),
                   waypoints_schema(3, beats[1:], trio.arena.lo, trio.arena.hi)):
        jsonschema.Draft202012Validator.check_schema(schema)
        # from_json_schema raises on what llama.cpp cannot turn into a grammar.
        assert LlamaGrammar.from_json_schema(json.dumps(schema), verbose=False) is not None


def test_actions_schema_is_a_union_keyed_on_the_primitive():
    schema = actions_schema(REGISTRY, 3, [0, 2])
    branches = schema["properties"]["actions"]["items"]["anyOf"]
    assert [b["properties"]["primitive"]["const"] for b in branches] == list(REGISTRY)
    rotate = branches[list(REGISTRY).index("rotate")]["properties"]["params"]["properties"]
    assert rotate["angle_deg"] == {"type": "number", "minimum": -720, "maximum": 720}
    assert rotate["axis"] == {"enum": ["x", "y", "z"]}


def test_decision_options_only_offer_what_flies(trio):
    # 4 s to turn: 720 degrees would need > 1.73 m/s for a drone 1 m from the centre.
    options = part_options(REGISTRY, ["rotate"], trio.positions, 4.0, trio)
    # The row lies along x at 1 m: turning it about x moves nothing, and 90 degrees about y
    # would put drone 0 at z = 0, under the floor limit of 0.1 m. Only z is offered.
    assert {o.params["axis"] for o in options} == {"z"}
    angles = sorted(o.params["angle_deg"] for o in options)
    assert 0 not in angles  # no turn is no motion
    assert 90 in angles and 720 not in angles and max(angles) > 90
    for option in options:
        # as the show flies it: evenly paced where that flies (the eased bell peaks 1.5x higher)
        limits = path_limits(flown_path(REGISTRY["rotate"], trio.positions, 4.0, option.params, trio))
        assert limits.peak_speed.max() <= trio.limits.v_max
        # Each option carries what it does: a turn about z is all circling.
        assert option.measures.circling > 0.95 and option.measures.mean_speed > 0
    # A formation's height stays inside the room.
    heights = [o.params["height_m"] for o in part_options(REGISTRY, ["form_circle"], trio.positions, 4.0, trio)]
    assert heights and all(trio.arena.min[2] <= h <= trio.arena.max[2] for h in heights)


def test_decision_excludes_primitives_for_named_drones():
    names = decision_primitives(REGISTRY)
    assert "move" not in names and "swap" not in names and "form_points" not in names
    assert {"rotate", "spiral", "form_circle"} <= set(names)


# -- prompts -------------------------------------------------------------------------------
def test_catalogue_is_generated_from_the_registry():
    text = prompt.catalogue(REGISTRY)
    for primitive in REGISTRY.values():
        assert f"- {primitive.name} ({primitive.kind}" in text and primitive.meaning in text
    assert "    angle_deg: number -720 to 720 deg, required; " in text
    assert "    axis: one of x, y, z, default \"z\"; axis to turn about (z is vertical)" in text
    assert "- move (motion; exactly 1 drone(s)): fly one drone to a point in the room" in text


def test_part_prompt_has_song_swarm_rules_and_request(trio):
    song = sectioned(32, 120, [-24, -9])
    part = plan_parts(song)[1]
    text = prompt.part_prompt(song, trio, part, 2, trio.positions, "an explosive chorus", "actions")
    assert "tempo 120 BPM" in text and "B1: beats 16-32" in text and "-9 dBFS" in text
    assert "beat,time_s,interval_s,novelty,dBFS,chord\n16,8.5,1,0.5,-9,N" in text
    assert "Top speed 1.73 m/s: at most 1.73 m from one listed beat (every 2 beat(s))" in text
    assert "Positions [x, y, z] in m, drone 0 first: [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]" in text
    assert text.endswith("The audience asked for: an explosive chorus")
    waypoints = prompt.part_prompt(song, trio, part, 2, trio.positions, "x", "waypoints")
    assert "in cm, drone 0 first: [[0, 0, 100], [100, 0, 100], [200, 0, 100]]" in waypoints


def test_chord_reading_counts_major_and_minor():
    assert prompt.chord_reading(["A:min", "A:min", "C:maj", "N"]) == "mostly minor (A:min 2, C:maj 1)"
    assert prompt.chord_reading(["N", "N"]) == "no clear chords"


@pytest.mark.parametrize("protocol", ["actions", "decision"])
def test_worked_example_is_a_valid_choreography(protocol):
    config = load_config(drones=10)
    song = analysis_from_beats(np.arange(13) * 0.5)
    session = DesignSession(song, config, protocol=protocol)
    example = _Composer(session)._example()
    assert json.dumps(example) in _Composer(session).system
    if protocol == "decision":  # the model names the primitive, the designer sets its values
        assert list(example) == ["primitive"]
        actions = [{"primitive": example["primitive"], "drones": "all", "start_beat": 0,
                    "end_beat": 12, "params": dict(REGISTRY[example["primitive"]].example)}]
    else:
        actions = example["actions"]
    choreography = parse_choreography({"actions": actions}, song, config)
    assert len({a.primitive for a in choreography.actions}) == len(actions)


def test_waypoint_example_is_valid():
    config = config_from_dict({"swarm": {"positions": [[-0.6, 0, 1.2], [0.6, 0, 1.2]]}})
    song = analysis_from_beats(np.arange(5) * 0.5)
    example = _Composer(DesignSession(song, config, modality="waypoints"))._example()
    rows = [{"beat": w["beat"], "positions": (np.array(w["positions"]) / 100).tolist()}
            for w in example["waypoints"]]
    assert parse_choreography({"modality": "waypoints", "waypoints": rows}, song, config).waypoints


# -- feedback on crafted answers -------------------------------------------------------------
def test_truncated_json(song, trio):
    text = feedback_for('{"reading": "calm", "actions": [{"primitive": "rot', song, trio)
    assert problems_of(text) == [
        "the answer is not valid JSON: Unterminated string starting at (line 1, column 47, "
        "character 46 of 50); it stops after 50 characters with brackets or a string still open: "
        "it was cut off, write a shorter answer"]


def test_broken_but_complete_json_is_not_called_truncated(song, trio):
    text = feedback_for('{"reading": "calm", "actions": [1, 2,]}', song, trio)
    assert problems_of(text) == [
        "the answer is not valid JSON: Expecting value (line 1, column 38, character 37 of 39), "
        "near '\", \"actions\": [1, 2,]}'"]


def test_wrong_types(song, trio):
    bad = answer(action(start="zero", params={"angle_deg": "ninety"}))
    assert problems_of(feedback_for(bad, song, trio)) == [
        "at actions[0].params.angle_deg: \"ninety\" is not of type 'number'",
        "at actions[0].start_beat: \"zero\" is not one of [0, 2, 4, 6, 8]"]


def test_unknown_primitive(song, trio):
    bad = answer(action("jump", params={}))
    assert problems_of(feedback_for(bad, song, trio)) == [
        "at actions[0].primitive: \"jump\" is not allowed here (one of " + ", ".join(REGISTRY) + ")"]


def test_out_of_range_value(song, trio):
    bad = answer(action(angle_deg=900))
    assert problems_of(feedback_for(bad, song, trio)) == [
        "at actions[0].params.angle_deg: 900 is greater than the maximum of 720"]


def test_too_fast_comes_back_with_speeds_from_the_motion_stage(song, trio):
    bad = answer(action(angle_deg=720))
    assert problems_of(feedback_for(bad, song, trio)) == [
        "action 0 (rotate) drone 0 would fly 5.89 m/s between beats 0 and 8, limit 1.73 m/s (2 of 3 drones)",
        "action 0 (rotate) drone 0 would accelerate at 34.70 m/s² between beats 0 and 8, limit 7.00 m/s² (2 of 3 drones)"]


def test_missing_beats(song, trio):
    bad = answer(action(end=4), action("hold", 4, 6, [0], params={}))
    assert problems_of(feedback_for(bad, song, trio)) == [
        "beats 4 to 6: drones 1-2 have no action", "beats 6 to 8: every drone has no action"]


def test_two_actions_on_one_drone(song, trio):
    bad = answer(action(), action("hold", 2, 4, [1], params={}))
    assert problems_of(feedback_for(bad, song, trio)) == ["beats 2 to 4: drone 1 has more than one action"]


def test_unknown_drone(song, trio):
    bad = answer(action(drones=[0, 5]))
    assert problems_of(feedback_for(bad, song, trio)) == ["at actions[0].drones[1]: 5 is greater than the maximum of 2"]


def test_waypoints_sending_two_drones_to_one_point(song, trio):
    bad = json.loads(json.dumps(WAYPOINTS_GOOD))
    bad["waypoints"][1]["positions"][2] = [100, 0, 100]
    assert problems_of(feedback_for(json.dumps(bad), song, trio, "waypoints")) == [
        "beat 4: drones 1 and 2 are both sent to [100, 0, 100] cm"]


def test_waypoints_with_too_many_drones(song, trio):
    bad = json.loads(json.dumps(WAYPOINTS_GOOD))
    bad["waypoints"][0]["positions"].append([0, 100, 100])
    assert problems_of(feedback_for(json.dumps(bad), song, trio, "waypoints")) == [
        "at waypoints[0].positions: has 4 item(s), at most 3 allowed"]


def test_waypoints_missing_a_beat(song, trio):
    bad = json.loads(json.dumps(WAYPOINTS_GOOD))
    bad["waypoints"][2]["beat"] = 2  # beat 6 missing, beat 2 twice
    assert problems_of(feedback_for(json.dumps(bad), song, trio, "waypoints")) == [
        "at waypoints[2].beat: 2 should be 6"]
    del bad["waypoints"][3]
    assert problems_of(feedback_for(json.dumps(bad), song, trio, "waypoints")) == [
        "at waypoints: has 3 item(s), needs at least 4", "at waypoints[2].beat: 2 should be 6"]


def test_waypoint_rows_without_three_numbers(song, trio):
    bad = json.loads(json.dumps(WAYPOINTS_GOOD))
    bad["waypoints"][3]["positions"][0] = [0, 100]
    assert problems_of(feedback_for(json.dumps(bad), song, trio, "waypoints")) == [
        "at waypoints[3].positions[0]: has 2 item(s), needs at least 3"]


def test_same_point_check_finds_near_duplicates_only():
    rows = np.array([[[0, 0, 1], [0.005, 0, 1], [1, 0, 1]]], dtype=float)
    assert feedback.same_point_problems([4], rows) == ["beat 4: drones 0 and 1 are both sent to [0, 0, 1] m"]
    assert feedback.same_point_problems([4], rows[:, [0, 2]]) == []


# -- the loop ----------------------------------------------------------------------------------
def test_gives_up_after_the_corrections_with_the_last_report(song, trio):
    backend = ScriptedBackend([answer(action(angle_deg=900))] * 3)
    with pytest.raises(DesignFailed) as caught:
        design(song, trio, "x", backend, protocol="actions", max_corrections=2)
    assert len(backend.requests) == 3 and len(caught.value.attempts) == 3
    assert isinstance(caught.value, ChoreographyError)
    assert caught.value.problems == ["at actions[0].params.angle_deg: 900 is greater than the maximum of 720"]
    assert str(caught.value).startswith("design of part 1/1 (beats 0-8) after 3 answer(s): 1 problem(s)")


def test_a_correction_resends_only_the_latest_answer_and_report(song, trio):
    answers = [answer(action(angle_deg=900 + k)) for k in range(3)]
    backend = ScriptedBackend(answers)
    with pytest.raises(DesignFailed) as caught:
        design(song, trio, "x", backend, protocol="actions", max_corrections=2)
    third = backend.requests[2]
    assert [m["role"] for m in third] == ["system", "user", "assistant", "user"]
    assert third[2]["content"] == answers[1] and "901 is greater" in third[3]["content"]
    assert [a.answer for a in caught.value.attempts] == answers  # every answer is still kept


class ValuesFirstBackend(FirstChoiceBackend):
    """Not a language model: first answers its first allowed primitive with values of its own
    (which a decision may not give), then as FirstChoiceBackend."""

    def complete(self, messages, schema=None, *, max_tokens=0, seed=0):
        if not self.requests:
            self.first = json.dumps({"primitive": schema["properties"]["primitive"]["enum"][0],
                                     "params": {"turns": 3}})
        return super().complete(messages, schema, max_tokens=max_tokens, seed=seed)


def test_a_decision_that_fails_takes_its_primitive_off_the_menu(trio):
    song = analysis_from_beats(np.arange(17) * 0.5)  # one part of 8 s
    backend = ValuesFirstBackend()
    result = design(song, trio, "x", backend)
    # The model names the primitive; its values are the designer's, never the model's.
    assert any("params" in p for p in result.attempts[0].problems)
    first = backend.schemas[0]["properties"]["primitive"]["enum"]
    offered = backend.schemas[1]["properties"]["primitive"]["enum"]
    assert len(first) > 1 and offered == first[1:]
    assert backend.requests[1][-1]["content"].splitlines()[-2] == (
        f"Pick another primitive than {first[0]}: one of " + ", ".join(offered) + ".")
    assert result.choreography.actions[0].primitive == offered[0]


def test_parts_are_merged_into_one_contiguous_choreography(trio):
    song = sectioned(32, 120, [-24, -9])
    backend = FirstChoiceBackend()
    result = design(song, trio, "x", backend)
    actions = result.choreography.actions
    assert [(a.start_beat, a.end_beat) for a in actions] == [(0, 16), (16, 31)]
    # The reading is the project's, from the music (the words "x" say nothing).
    assert result.choreography.reading.startswith("Music: ") and "could not read" in result.choreography.reading
    # Each part's prompt is its own music: the second part's loudness, not the first's.
    assert "beats 16-31" in backend.requests[1][1]["content"] and "loudness -9 dBFS" in backend.requests[1][1]["content"]
    # The first part's primitive may not come back in the second.
    allowed = backend.requests[1][1]["content"].split("Primitives allowed in this part: ")[1].split(".")[0]
    assert actions[0].primitive not in allowed.split(", ") and actions[1].primitive in allowed.split(", ")


def test_a_long_song_is_designed_in_parts_of_bounded_size(trio):
    song = sectioned(400, 120, [-20, -12, -16, -8, -24])  # 200 s, sections of 80 beats
    backend = FirstChoiceBackend()
    result = design(song, trio, "x", backend)
    actions = result.choreography.actions
    assert len(actions) == len(plan_parts(song, max_beats=DECISION_PART_BEATS)) >= 15
    assert actions[0].start_beat == 0 and actions[-1].end_beat == 399
    assert all(a.end_beat == b.start_beat for a, b in zip(actions, actions[1:]))
    assert all(a.primitive != b.primitive for a, b in zip(actions, actions[1:]))
    # Every request is one part's worth: its size does not grow with the song.
    sizes = [len(request[1]["content"]) for request in backend.requests]
    assert max(sizes) < 2 * min(sizes) and max(sizes) < 3000
    assert parse_choreography(result.choreography.to_dict(), song, trio) == result.choreography


def test_refine_keeps_every_version_and_a_failed_refinement_changes_nothing(song, trio):
    session = design(song, trio, "a quarter turn", ScriptedBackend([GOOD]), protocol="actions").session
    faster = answer(action(angle_deg=180))
    result = refine(session, "faster", ScriptedBackend([faster]))
    assert result.version == 1 and session.current.actions[0].params["angle_deg"] == 180
    sent = ScriptedBackend([answer(action(angle_deg=900))] * 4)
    with pytest.raises(DesignFailed):
        refine(session, "much faster", sent)
    assert len(sent.requests) == 4  # 1 + 3 corrections for a refinement
    assert session.current_index == 1 and len(session.versions) == 2
    prompt_text = sent.requests[0][1]["content"]
    assert "Earlier requests: a quarter turn | faster" in prompt_text
    assert '"angle_deg": 180' in prompt_text and prompt_text.endswith("Change it as asked: much faster")
    assert session.revert(0).actions[0].params["angle_deg"] == 90
    with pytest.raises(ChoreographyError, match="no version 5"):
        session.revert(5)


def test_refining_waypoints_shows_the_current_rows_in_centimetres(song, trio):
    session = design(song, trio, "still", ScriptedBackend([json.dumps(WAYPOINTS_GOOD)]),
                     modality="waypoints").session
    higher = json.loads(json.dumps(WAYPOINTS_GOOD))
    for row in higher["waypoints"]:
        row["positions"] = [[x, y, z + 30] for x, y, z in row["positions"]]
    backend = ScriptedBackend([json.dumps(higher)])
    result = refine(session, "higher", backend)
    assert '{"beat": 2, "positions": [[0, 0, 100], [100, 0, 100], [200, 0, 100]]}' in backend.requests[0][1]["content"]
    assert result.choreography.waypoints[0].positions[:, 2].tolist() == [1.3, 1.3, 1.3]


def test_session_round_trips_through_json(song, trio):
    session = design(song, trio, "a quarter turn", ScriptedBackend([GOOD]), protocol="actions").session
    refine(session, "faster", ScriptedBackend([answer(action(angle_deg=180))]))
    session.revert(0)
    loaded = DesignSession.from_json(session.to_json())
    assert loaded.to_dict() == session.to_dict()
    assert loaded.current == session.current and loaded.requests == ["a quarter turn", "faster"]


# -- backends without a server --------------------------------------------------------------
def test_backend_from_spec():
    assert isinstance(backend_from_spec("local"), LocalBackend)
    remote = backend_from_spec("http://127.0.0.1:9/v1", model="m")
    assert isinstance(remote, OpenAIBackend) and remote.structured == "json_object"
    assert backend_from_spec("https://api.openai.com/v1", model="gpt-4o").structured == "json_schema"
    with pytest.raises(LLMError, match="expected 'local', an http"):
        backend_from_spec("gpt-4")
    with pytest.raises(LLMError, match="no such model file"):
        backend_from_spec("/nowhere/model.gguf")


def test_dead_server_is_a_clear_error(song, trio):
    backend = OpenAIBackend(base_url="http://127.0.0.1:9/v1", model="m", max_retries=1, timeout=5)
    with pytest.raises(LLMError) as caught:
        design(song, trio, "x", backend)
    assert isinstance(caught.value, SwarmGPTError)
    assert str(caught.value) == ("http://127.0.0.1:9/v1: cannot connect to the language model server "
                                 "([Errno 111] Connection refused) after 1 retries; is it running?")


def test_prompt_mode_cuts_the_json_out_of_chatter():
    text = 'Sure! Here it is:\n```json\n{"primitive": "helix"}\n```\nEnjoy.'
    assert extract_json_text(text) == '{"primitive": "helix"}'
    assert extract_json_text("no json here") == "no json here"


def test_scripted_backend_says_when_it_runs_out(song, trio):
    with pytest.raises(LLMError, match="request 2 but only 1 answer"):
        design(song, trio, "x", ScriptedBackend([answer(action(angle_deg=900))]), protocol="actions")


def test_every_answer_is_observed_as_it_arrives(song, trio):
    seen = []
    backend = ScriptedBackend([answer(action(angle_deg=900)), GOOD])
    design(song, trio, "x", backend, protocol="actions",
           on_attempt=lambda attempt, n_parts: seen.append((attempt.ok, n_parts, len(backend.requests))))
    assert seen == [(False, 1, 1), (True, 1, 2)]  # each reported before the next request


def test_an_option_ends_with_every_drone_though_screened_on_fewer():
    """Options are measured on at most SCREEN_DRONES drones, but a refinement compares where
    they leave the whole swarm with the current design (a 50-drone refinement crashed on it)."""
    from swarmgpt.choreo import levels
    from swarmgpt.motion import REGISTRY

    config = load_config(drones=50)
    assert config.n_drones > levels.SCREEN_DRONES
    option = levels.evaluate(REGISTRY["rotate"], {"angle_deg": 30, "axis": "z"}, config.positions, 8.0, config)
    assert option.end.shape == (50, 3)
