"""The design loop: ask the model part by part, check every answer, hand the problems back with
their numbers, and keep every version of the conversation.

``design`` makes the first version of a show, ``refine`` changes the current one as the person
asks. Both go through the song's parts (:mod:`swarmgpt.choreo.parts`); each part is one small
request that sees where the drones are when it starts, so long songs never overflow the
context. An answer is checked against its schema, then the choreography so far is validated and
rendered by the motion stage; any problem goes back to the model, at most ``max_corrections``
times per part, before the design fails with the last report. A failed refinement leaves the
current version as it was.

Three answer protocols (see :mod:`swarmgpt.choreo.schema`): ``decision`` (one primitive per
part with listed parameter values: what a 135M model can do), ``actions`` (a free list of
actions per part) and ``waypoints``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any, Callable, Literal

import numpy as np

from swarmgpt.choreo import check, feedback, prompt
from swarmgpt.choreo.backends import Backend, Message
from swarmgpt.choreo.brief import Brief, Goal, make_brief
from swarmgpt.choreo.levels import Option, decision_primitives, flies_exactly, part_options
from swarmgpt.choreo.measures import Measures, measure_reference, primitives_in, same_motion
from swarmgpt.choreo.parts import (MAX_PART_BEATS, Part, analysis_until, grid_step, parts_of_actions,
                                   plan_parts, split_part)
from swarmgpt.choreo.schema import CM_PER_M, actions_schema, decision_schema, waypoints_schema
from swarmgpt.config import SwarmConfig, config_from_dict
from swarmgpt.errors import ChoreographyError
from swarmgpt.motion import REGISTRY, parse_choreography, render
from swarmgpt.motion.types import Choreography, Reference
from swarmgpt.music.types import MusicAnalysis

Modality = Literal["primitives", "waypoints"]
PrimitiveProtocol = Literal["decision", "actions"]
SESSION_FORMAT = "swarmgpt.design-session/1"
#: Longest part of a decision, beats: one eased primitive per part is slow at its ends, so
#: shorter parts let the speed follow the music more closely.
DECISION_PART_BEATS = 16
#: A part may not reuse the primitives of this many parts before it (decision protocol).
VARIETY_WINDOW = 2
_TOKENS_PER_ACTION = 110
_TOKENS_PER_POINT = 14
_ANSWER_OVERHEAD = 120
#: A decision names one primitive: about 8 tokens.
DECISION_ANSWER_TOKENS = 32
WAYPOINT_ANSWER_TOKENS = 2000


@dataclasses.dataclass(frozen=True)
class Attempt:
    """One answer of the model and what was wrong with it (nothing, when accepted)."""

    version: int
    part: int
    answer: str
    problems: tuple[str, ...]
    seconds: float  # model time, s
    model: str
    truncated: bool = False

    @property
    def ok(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "problems": list(self.problems)}


@dataclasses.dataclass(frozen=True)
class Version:
    """One accepted design: the request that led to it and how it came about."""

    choreography: Choreography
    request: str
    attempts: tuple[Attempt, ...]
    seconds: float  # wall time of the whole design, s
    brief: dict[str, Any] | None = None  # asked -> got per target (see DesignResult.brief)


@dataclasses.dataclass(frozen=True, eq=False)
class DesignResult:
    """What ``design``/``refine`` return.

    Attributes:
        choreography: the new current design.
        version: its number in the session.
        messages: the conversation of this design (system prompt once, then every part's
            request, answers and corrections).
        attempts: every answer, in order.
        seconds: wall time, s.
        session: the session, which now holds this version as current.
        brief: the brief report: ``request``, ``reading`` (what the project reads in the words
            and the music), ``changed``, ``targets`` (name, scope, asked, got, ok and the
            numbers), ``unchanged_parts``, ``notes``, ``parts``.
        changed: False when a refinement changed nothing (then no version was added and
            ``version`` is the current one).
    """

    choreography: Choreography
    version: int
    messages: tuple[Message, ...]
    attempts: tuple[Attempt, ...]
    seconds: float
    session: "DesignSession"
    brief: dict[str, Any] = dataclasses.field(default_factory=dict)
    changed: bool = True

    @property
    def corrections(self) -> int:
        """Answers that had to be corrected."""
        return sum(not a.ok for a in self.attempts)


class DesignFailed(ChoreographyError):
    """The model did not produce a valid part within its corrections. ``problems`` is the last
    report; ``attempts`` every answer of this design."""

    def __init__(self, problems: list[str], source: str, attempts: Sequence[Attempt], seconds: float):
        super().__init__(problems, source)
        self.attempts = tuple(attempts)
        self.seconds = seconds


class DesignSession:
    """A conversation about one show: every message, every accepted version, the current one.

    Args:
        analysis, config: the song and the swarm.
        modality: ``primitives`` or ``waypoints``.
        protocol: for primitives, ``decision`` (default) or ``actions``.
        seed: base seed of every request.
    """

    def __init__(self, analysis: MusicAnalysis, config: SwarmConfig, modality: Modality = "primitives",
                 protocol: PrimitiveProtocol = "decision", seed: int = 0):
        if modality not in ("primitives", "waypoints"):
            raise ChoreographyError([f"modality must be primitives or waypoints, got {modality!r}"], "design")
        if protocol not in ("decision", "actions"):
            raise ChoreographyError([f"protocol must be decision or actions, got {protocol!r}"], "design")
        self.analysis = analysis
        self.config = config
        self.modality = modality
        self.protocol = protocol
        self.seed = seed
        self.messages: list[Message] = []
        self.versions: list[Version] = []
        self.current_index: int | None = None

    @property
    def current(self) -> Choreography:
        """The current design."""
        if self.current_index is None:
            raise ChoreographyError(["nothing designed yet"], "design session")
        return self.versions[self.current_index].choreography

    @property
    def requests(self) -> list[str]:
        """The person's requests of the versions so far, oldest first."""
        return [v.request for v in self.versions]

    def revert(self, k: int) -> Choreography:
        """Make version ``k`` current again (every version is kept)."""
        if not 0 <= k < len(self.versions):
            raise ChoreographyError([f"no version {k}; versions are 0..{len(self.versions) - 1}"],
                                    "design session")
        self.current_index = k
        return self.current

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": SESSION_FORMAT,
            "analysis": self.analysis.to_dict(),
            "config": self.config.to_dict(),
            "modality": self.modality, "protocol": self.protocol, "seed": self.seed,
            "messages": list(self.messages),
            "versions": [{"request": v.request, "seconds": v.seconds,
                          "choreography": v.choreography.to_dict(),
                          "attempts": [a.to_dict() for a in v.attempts], "brief": v.brief}
                         for v in self.versions],
            "current": self.current_index,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "DesignSession":
        if data.get("format") != SESSION_FORMAT:
            raise ChoreographyError([f"not a {SESSION_FORMAT} file (format={data.get('format')!r})"],
                                    "design session")
        analysis = MusicAnalysis.from_dict(data["analysis"])
        config = config_from_dict(data["config"], source="design session config")
        session = cls(analysis, config, data["modality"], data["protocol"], data["seed"])
        session.messages = [dict(m) for m in data["messages"]]
        for v in data["versions"]:
            attempts = tuple(Attempt(**{**a, "problems": tuple(a["problems"])}) for a in v["attempts"])
            choreography = parse_choreography(v["choreography"], analysis, config)
            session.versions.append(Version(choreography, v["request"], attempts, v["seconds"], v.get("brief")))
        session.current_index = data["current"]
        return session

    @classmethod
    def from_json(cls, text: str) -> "DesignSession":
        return cls.from_dict(json.loads(text))


#: ``on_attempt(attempt, n_parts)``: called after every answer, so a caller can show each
#: self-correction as it happens.
AttemptObserver = Callable[[Attempt, int], None]


def design(analysis: MusicAnalysis, config: SwarmConfig, request: str, backend: Backend,
           modality: Modality = "primitives", max_corrections: int = 2, *,
           protocol: PrimitiveProtocol = "decision", seed: int = 0,
           on_attempt: AttemptObserver | None = None) -> DesignResult:
    """Design a show for ``analysis`` and ``config`` as ``request`` asks.

    Raises:
        DesignFailed: a part stayed invalid after ``max_corrections`` corrections.
        LLMError: the model could not be reached.
    """
    session = DesignSession(analysis, config, modality, protocol, seed)
    return _compose(session, request, backend, max_corrections, refining=False, on_attempt=on_attempt)


def refine(session: DesignSession, message: str, backend: Backend, max_corrections: int = 3, *,
           on_attempt: AttemptObserver | None = None) -> DesignResult:
    """Change the session's current design as ``message`` asks; on success the result becomes
    the current version, on failure (:class:`DesignFailed`) the current version stays."""
    session.current  # noqa: B018  (fails clearly when nothing was designed yet)
    return _compose(session, message, backend, max_corrections, refining=True, on_attempt=on_attempt)


class _Composer:
    """The per-design constants and the per-part steps of the loop."""

    def __init__(self, session: DesignSession):
        self.session = session
        self.analysis, self.config = session.analysis, session.config
        self.kind: prompt.AnswerKind = "waypoints" if session.modality == "waypoints" else session.protocol
        self.parts = plan_parts(self.analysis, max_beats=self._part_beats())
        if not self.parts:
            raise ChoreographyError([f"the song has {self.analysis.n_beats} beat(s); need at least 2"], "design")
        self.names = decision_primitives(REGISTRY) if self.kind == "decision" else list(REGISTRY)
        self.system = prompt.system_prompt(REGISTRY, self.kind, self._example(), self.names)

    def _part_beats(self) -> int:
        """Longest part, beats (decisions: :data:`DECISION_PART_BEATS`); waypoint answers grow
        with the swarm, so their parts shrink
        until an answer is about :data:`WAYPOINT_ANSWER_TOKENS` long (at least one row)."""
        if self.kind == "decision":
            return DECISION_PART_BEATS
        if self.kind != "waypoints":
            return MAX_PART_BEATS
        every = grid_step(self.analysis.beat_times)
        rows = WAYPOINT_ANSWER_TOKENS // (self.config.n_drones * _TOKENS_PER_POINT)
        return every * int(np.clip(rows, 1, MAX_PART_BEATS // every))

    # -- what the model sees -------------------------------------------------------------
    def _example(self) -> dict[str, Any]:
        """A worked example answer built from real registry entries."""
        if self.kind == "waypoints":
            return {"reading": "bright, major; the pair opens up then closes",
                    "waypoints": [{"beat": 2, "positions": [[-60, 0, 120], [60, 0, 120]]},
                                  {"beat": 4, "positions": [[-30, 0, 150], [30, 0, 150]]}]}
        with_example = [n for n in self.names if REGISTRY[n].example]
        if self.kind == "decision":
            return {"primitive": with_example[0]}
        formation = next(n for n in with_example if REGISTRY[n].kind == "formation")
        motion = next(n for n in with_example if REGISTRY[n].kind == "motion" and REGISTRY[n].drone_count is None)
        hold = next(n for n in self.names if REGISTRY[n].kind == "hold")
        return {"reading": "calm, major; gather, turn, rest", "actions": [
            {"primitive": formation, "drones": "all", "start_beat": 0, "end_beat": 4,
             "params": dict(REGISTRY[formation].example)},
            {"primitive": motion, "drones": "all", "start_beat": 4, "end_beat": 8,
             "params": dict(REGISTRY[motion].example)},
            {"primitive": hold, "drones": "all", "start_beat": 8, "end_beat": 12, "params": {}}]}

    def duration(self, part: Part) -> float:
        return float(self.analysis.beat_times[part.end_beat] - self.analysis.beat_times[part.start_beat])

    def options(self, part: Part, start: np.ndarray, goal: Goal, before: Measures | None,
                want: tuple[str, ...], recent: Sequence[str], old_end: np.ndarray | None,
                allowed: set[str] | None) -> tuple[dict[str, dict[str, Any]], list[Option], bool]:
        """Decision protocol: the options offered for this part (flyable, within its goal where
        any is), as {primitive: its parameter values}; the options themselves; and whether they
        meet the goal."""
        duration = self.duration(part)
        found = part_options(REGISTRY, self.names, start, duration, self.config)
        kinds = {name: REGISTRY[name].kind for name in self.names}
        offered, fits = check.choose(found, kinds, goal, before, self.config.limits.v_max, want,
                                     recent[-VARIETY_WINDOW:], old_end, allowed,
                                     (self.config.arena.lo, self.config.arena.hi),
                                     lambda o: flies_exactly(REGISTRY[o.primitive], o.params, start, duration, self.config))
        menu = {option.primitive: option.params for option in offered}  # one option per primitive
        return menu or {n: {} for n in self.names if REGISTRY[n].kind == "hold"}, offered, fits

    def schema(self, part: Part, levels: Mapping[str, Any]) -> tuple[dict[str, Any], int]:
        """The answer schema of ``part`` and a token budget for the answer."""
        n = self.config.n_drones
        if self.kind == "decision":
            return decision_schema(list(levels)), DECISION_ANSWER_TOKENS
        if self.kind == "actions":
            return (actions_schema(REGISTRY, n, part.grid),
                    _ANSWER_OVERHEAD + _TOKENS_PER_ACTION * max(4, len(part.grid)))
        beats = part.grid[1:]
        return (waypoints_schema(n, beats, self.config.flight_arena.lo, self.config.flight_arena.hi),
                _ANSWER_OVERHEAD + len(beats) * (n * _TOKENS_PER_POINT + 12))

    def current_of(self, part: Part, choreography: Choreography) -> str:
        """The part's share of a design, as the model writes it."""
        if self.kind == "waypoints":
            rows = [{"beat": w.beat, "positions": np.rint(w.positions * CM_PER_M).astype(int).tolist()}
                    for w in choreography.waypoints if part.start_beat < w.beat <= part.end_beat]
            return json.dumps({"waypoints": rows})
        actions = [a.to_dict() for a in choreography.actions
                   if part.start_beat <= a.start_beat < part.end_beat]
        if self.kind == "decision" and actions:
            return json.dumps({"primitive": actions[0]["primitive"]})
        return json.dumps({"actions": actions})

    # -- checking an answer ----------------------------------------------------------------
    def items(self, data: dict[str, Any], part: Part, menu: Mapping[str, dict[str, Any]]
              ) -> tuple[list[dict[str, Any]], list[str]]:
        """The answer as choreography items (actions or waypoints, SI) and the problems the
        schema cannot see (beats without an action, drones sent to one point); a decision's
        values come from the ``menu`` it chose from."""
        n = self.config.n_drones
        if self.kind == "decision":
            return [{"primitive": data["primitive"], "drones": "all", "start_beat": part.start_beat,
                     "end_beat": part.end_beat, "params": dict(menu[data["primitive"]])}], []
        if self.kind == "actions":
            spans = [(range(n) if a["drones"] == "all" else a["drones"], a["start_beat"], a["end_beat"])
                     for a in data["actions"]]
            return list(data["actions"]), feedback.coverage_problems(spans, n, part.start_beat, part.end_beat)
        rows = data["waypoints"]  # the schema fixed their beats: one row per grid beat, in order
        beats = [r["beat"] for r in rows]
        positions = np.array([r["positions"] for r in rows], dtype=float) / CM_PER_M
        problems = feedback.same_point_problems(beats, positions, unit="cm", scale=CM_PER_M)
        return [{"beat": b, "positions": p.tolist()} for b, p in zip(beats, positions)], problems

    def validate(self, items: list[dict[str, Any]], part: Part) -> tuple[Reference | None, list[str]]:
        """Validate and render the choreography of the parts so far plus this answer."""
        key = "waypoints" if self.kind == "waypoints" else "actions"
        so_far = analysis_until(self.analysis, part.end_beat)
        try:
            choreography = parse_choreography({"modality": self.session.modality, key: items}, so_far, self.config)
        except ChoreographyError as exc:
            return None, exc.problems
        reference = render(choreography, so_far, self.config)
        if self.kind == "waypoints":  # checked in the model's own centimetres already
            return reference, []
        at = np.isin(reference.waypoint_beats, part.grid[1:])
        return reference, feedback.same_point_problems(
            reference.waypoint_beats[at], reference.waypoint_pos[:, at].transpose(1, 0, 2))

    def end_positions(self, reference: Reference, part: Part) -> np.ndarray:
        """Where the drones are at the part's last beat, shape (n, 3), m."""
        index = int(round(self.analysis.beat_times[part.end_beat] * reference.rate_hz))
        return reference.pos[:, min(index, reference.pos.shape[1] - 1)]


def _seed(session: DesignSession, version: int, part: int, attempt: int) -> int:
    return (session.seed * 7919 + version * 1009 + part * 31 + attempt) % (2 ** 31)


@dataclasses.dataclass
class _PartOutcome:
    """What asking for one part gave: the accepted answer, or the last problems.

    ``missed``: what the accepted answer still misses of the brief (when the corrections ran
    out on the brief alone: the design stands, and the report says ✗)."""

    problems: list[str]
    data: Any = None
    items: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    reference: Reference | None = None
    missed: list[str] = dataclasses.field(default_factory=list)


#: ``verify(reference, items)``: what an answer that validated misses of the brief.
Verifier = Callable[[Reference, list[dict[str, Any]]], list[str]]


def _ask_part(composer: _Composer, backend: Backend, conversation: list[Message], part: Part,
              levels: dict[str, dict[str, Any]], accepted: list[dict[str, Any]],
              version: int, max_corrections: int, attempts: list[Attempt],
              on_attempt: Callable[[Attempt], None], verify: Verifier | None = None) -> _PartOutcome:
    """Ask for one part until an answer validates and meets the brief, or the corrections run
    out; every answer and correction is appended to ``conversation`` and ``attempts``.

    In the decision protocol a primitive whose answer failed is not offered again for this
    part: a small model tends to repeat itself, so the grammar steers it to another choice.
    An answer that validates but misses the brief goes back like any problem; when the
    corrections run out, the best valid answer (fewest misses) stands and its misses are kept.
    """
    outcome = _PartOutcome([])
    best: _PartOutcome | None = None
    levels = dict(levels)
    for attempt in range(max_corrections + 1):
        schema, max_tokens = composer.schema(part, levels)
        # The model sees the request with only its latest answer and report: earlier failed
        # answers tell it nothing more and overflowed an 8k context at 50+ drones.
        window = conversation if len(conversation) <= 4 else conversation[:2] + conversation[-2:]
        answer = backend.complete(window, schema, max_tokens=max_tokens,
                                  seed=_seed(composer.session, version, part.index, attempt))
        data, problems = feedback.parse_json(answer.text, answer.truncated)
        outcome = _PartOutcome(problems, data)
        if not outcome.problems:
            outcome.problems = feedback.schema_problems(outcome.data, schema)
        if not outcome.problems:
            outcome.items, outcome.problems = composer.items(outcome.data, part, levels)
        if not outcome.problems:
            outcome.reference, outcome.problems = composer.validate(accepted + outcome.items, part)
        if not outcome.problems and verify is not None:
            outcome.missed = verify(outcome.reference, outcome.items)
            if best is None or len(outcome.missed) < len(best.missed):
                best = outcome
            outcome = dataclasses.replace(outcome, problems=list(outcome.missed))
        attempts.append(Attempt(version, part.index, answer.text, tuple(outcome.problems),
                                answer.seconds, answer.model, answer.truncated))
        on_attempt(attempts[-1])
        conversation.append({"role": "assistant", "content": answer.text})
        if not outcome.problems:
            break
        note = ""
        if composer.kind == "actions" and accepted:
            note = (f"(In lines starting 'action N', N counts the actions of the whole show so far: "
                    f"yours start at {len(accepted)}.)")
        failed = outcome.data.get("primitive") if isinstance(outcome.data, dict) else None
        if composer.kind == "decision" and failed in levels and len(levels) > 1:
            del levels[failed]
            note = f"Pick another primitive than {failed}: one of {', '.join(levels)}."
        conversation.append({"role": "user", "content": prompt.correction_prompt(outcome.problems, note)})
    if outcome.problems and best is not None:
        return dataclasses.replace(best, problems=[])
    return outcome


def _end_of(reference: Reference, beat_times: np.ndarray, beat: int) -> np.ndarray:
    """Positions at a beat, shape (n, 3), m."""
    return reference.pos[:, int(np.argmin(np.abs(reference.t - beat_times[beat])))]


def _pieces(parts: Sequence[Part], brief: Brief, kind: str, refining: bool) -> list[tuple[int, Part, tuple[str, ...]]]:
    """(part number, piece, primitives it should use) in order: a decision part that names
    several motions is cut into one piece per motion."""
    plan = []
    for k, part in enumerate(parts):
        goal = brief.goals[k]
        wants = goal.want if goal.in_scope or not refining else ()
        if kind == "decision" and len(wants) > 1:
            for j, piece in enumerate(split_part(part, len(wants))):
                plan.append((k, piece, wants[j]))
        else:
            plan.append((k, part, wants[0] if wants else ()))
    return [(k, dataclasses.replace(piece, index=i), want) for i, (k, piece, want) in enumerate(plan)]


def _variety_menu(brief: Brief, k: int, names: Sequence[str], before_used: Sequence[list[str]] | None,
                  chosen: dict[int, list[str]]) -> set[str] | None:
    """The primitives part ``k`` may use when the brief asks more/less variety there."""
    direction = dict(brief.goals[k].changes).get("variety", 0)
    if not direction or before_used is None:
        return None
    scope = [j for j, g in enumerate(brief.goals) if dict(g.changes).get("variety", 0) == direction]
    if direction > 0:
        used = {p for j in scope for p in before_used[j]} | {p for j in scope for p in chosen.get(j, [])}
        return set(names) - used
    counts = Counter(p for j in scope for p in before_used[j])
    return {counts.most_common(1)[0][0]} if counts else None


def _compose(session: DesignSession, request: str, backend: Backend, max_corrections: int,
             refining: bool, on_attempt: AttemptObserver | None = None) -> DesignResult:
    """Read the brief, design every part in turn against it (keeping the parts a refinement's
    words do not name), validate the merged choreography of the whole song and report asked →
    got per target."""
    started = time.perf_counter()
    composer = _Composer(session)
    analysis, config = session.analysis, session.config
    times = analysis.beat_times
    version = len(session.versions)
    current = session.current if refining else None
    history = session.requests if refining else []
    parts = composer.parts
    if current is not None and composer.kind == "decision":
        parts = parts_of_actions(analysis, current.actions) or parts
    spans = [(p.start_beat, p.end_beat) for p in parts]
    labels = [p.label for p in parts]
    brief = make_brief(request, analysis, spans, labels, config.limits.v_max, refining,
                       float(config.arena.hi[2]))
    before_reference = render(current, analysis, config) if current is not None else None
    before_used = [primitives_in(current, a, b) for a, b in spans] if current is not None else None
    if refining and not brief.targets:
        report = _report(brief, analysis, config, labels, current, before_reference, before_reference,
                         before_used, changed=False)
        return DesignResult(current, session.current_index, (), (), time.perf_counter() - started,
                            session, report, changed=False)

    system: Message = {"role": "system", "content": composer.system}
    messages: list[Message] = [system]
    attempts: list[Attempt] = []
    accepted: list[dict[str, Any]] = []
    recent: list[str] = []
    chosen: dict[int, list[str]] = {}
    positions = np.asarray(config.positions, dtype=float)
    plan = _pieces(parts, brief, composer.kind, refining)
    n_parts = len(plan)
    v_max = config.limits.v_max

    def observe(attempt: Attempt) -> None:
        if on_attempt is not None:
            on_attempt(attempt, n_parts)

    for k, piece, want in plan:
        goal = brief.goals[k]
        span = (piece.start_beat, piece.end_beat)
        where = f"at beats {span[0]}-{span[1]}"
        before = (measure_reference(before_reference, times, [span])[0]
                  if before_reference is not None else None)
        if refining and not goal.in_scope:
            kept = [a.to_dict() for a in current.actions if span[0] <= a.start_beat and a.end_beat <= span[1]]
            reference, problems = composer.validate(accepted + kept, piece) if kept else (None, ["empty"])
            if not problems:
                accepted += kept
                recent += [a["primitive"] for a in kept]
                positions = composer.end_positions(reference, piece)
                continue
        levels: dict[str, dict[str, Any]] = {}
        fits = True
        if composer.kind == "decision":
            old_end = _end_of(before_reference, times, span[1]) if before_reference is not None else None
            menu_of = _variety_menu(brief, k, composer.names, before_used, chosen)
            levels, _, fits = composer.options(piece, positions, goal, before, want,
                                               [] if menu_of and len(menu_of) == 1 else recent, old_end, menu_of)

        def verify(reference: Reference, items: list[dict[str, Any]]) -> list[str]:
            measured = measure_reference(reference, times, [span])[0]
            used = [item.get("primitive", "") for item in items]
            primitive = next((p for p in used if p in want), used[0] if used else "")
            kind = REGISTRY[primitive].kind if primitive in REGISTRY else "motion"
            return check.goal_problems(goal, kind, primitive, measured, before, v_max, want, where)

        ask = prompt.part_prompt(
            analysis, config, piece, n_parts, positions, request, composer.kind, history,
            current=composer.current_of(piece, current) if current is not None else None,
            allowed=list(levels) if composer.kind == "decision" else None,
            brief=_brief_line(goal, want, before, v_max, refining))
        conversation: list[Message] = [system, {"role": "user", "content": ask}]
        outcome = _ask_part(composer, backend, conversation, piece, levels, accepted, version,
                            max_corrections, attempts, observe, verify if fits else None)
        messages.extend(conversation[1:])
        if outcome.problems:
            session.messages.extend(messages)  # the failed exchange stays in the conversation
            raise DesignFailed(
                outcome.problems, f"design of part {piece.index + 1}/{n_parts} (beats "
                f"{piece.start_beat}-{piece.end_beat}) after {max_corrections + 1} answer(s)",
                attempts, time.perf_counter() - started)
        accepted += outcome.items
        used = [item.get("primitive", "") for item in outcome.items]
        recent += used
        chosen.setdefault(k, []).extend(used)
        positions = composer.end_positions(outcome.reference, piece)

    key = "waypoints" if composer.kind == "waypoints" else "actions"
    final = parse_choreography({"modality": session.modality, "reading": check.describe(brief, analysis, labels),
                                key: accepted}, analysis, config)
    changed = current is None or final.to_dict() | {"reading": ""} != current.to_dict() | {"reading": ""}
    after_reference = render(final, analysis, config)
    report = _report(brief, analysis, config, labels, final, before_reference, after_reference, before_used,
                     changed=changed)
    seconds = time.perf_counter() - started
    session.messages.extend(messages)
    if not changed:
        return DesignResult(current, session.current_index, tuple(messages), tuple(attempts), seconds,
                            session, report, changed=False)
    session.versions.append(Version(final, request, tuple(attempts), seconds, report))
    session.current_index = version
    return DesignResult(final, version, tuple(messages), tuple(attempts), seconds, session, report)


def _brief_line(goal: Goal, want: tuple[str, ...], before: Measures | None, v_max: float, refining: bool) -> str:
    """What the brief asks of one part, for the model."""
    from swarmgpt.choreo.brief import CHANGE_WORDS, speed_band

    bits = []
    if not refining:
        lo, hi = speed_band(goal.energy, v_max)
        bits.append(f"{check.level_name(goal.energy)} energy"
                    f" ({'asked' if goal.energy_words else 'from the music'}), mean speed {lo:.2f}-{hi:.2f} m/s")
    bits += [CHANGE_WORDS[m][0 if d > 0 else 1] + " than now" for m, d in goal.changes]
    if want:
        bits.append("use " + " or ".join(want))
    if goal.avoid:
        bits.append("no " + ", ".join(sorted(goal.avoid)))
    return "; ".join(bits)


def _report(brief: Brief, analysis: MusicAnalysis, config: SwarmConfig, labels: Sequence[str],
            choreography: Choreography, before_reference: Reference | None, after_reference: Reference,
            before_used: Sequence[list[str]] | None, changed: bool) -> dict[str, Any]:
    """The brief report saved with a version (``brief.json``): asked → got per target."""
    times = analysis.beat_times
    spans = list(brief.spans)
    after = measure_reference(after_reference, times, spans)
    before = measure_reference(before_reference, times, spans) if before_reference is not None else None
    used = [primitives_in(choreography, a, b) for a, b in spans]
    seconds = np.array([times[b] - times[a] for a, b in spans])
    targets = check.target_lines(brief, seconds, after, used, before, before_used, config.limits.v_max)
    unchanged = []
    if brief.refining and before_reference is not None:
        for k, goal in enumerate(brief.goals):
            if not goal.in_scope:
                unchanged.append({"part": k, "beats": f"{spans[k][0]}-{spans[k][1]}",
                                  "identical": same_motion(before_reference, after_reference, times, spans[k])})
    return {
        "request": brief.request, "reading": check.describe(brief, analysis, labels), "changed": bool(changed),
        "readable": brief.reading.readable, "notes": list(brief.notes), "targets": targets,
        "unchanged_parts": unchanged,
        "parts": [{"part": k, "beats": f"{a}-{b}", "label": labels[k], "music_energy": round(float(brief.music_energy[k]), 3),
                   "energy": round(brief.goals[k].energy, 3), "primitives": used[k], "measures": after[k].to_dict(),
                   **({"before": before[k].to_dict()} if before is not None else {})}
                  for k, (a, b) in enumerate(spans)],
    }
