"""The pipeline: song + swarm + design -> a certified show version, saved to a folder.

This is the one place where the stages meet; the CLI and the web app both call these functions
and add nothing of their own. Each stage reports progress through ``report(stage, fraction,
message)`` so a progress bar (CLI) or an event stream (web) can show it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from pathlib import Path
from typing import Any, Callable, Iterator

from swarmgpt import motion, music, safety
from swarmgpt.config import SwarmConfig
from swarmgpt.errors import ChoreographyError, ShowError
from swarmgpt.lights import LightStyle, LightTrack, light_track
from swarmgpt.motion.types import Choreography
from swarmgpt.music.types import MusicAnalysis
from swarmgpt.show import (Show, ShowVersion, add_version, load_show, now_iso, save_new_show,
                           save_session, save_version_extra, write_atomic)

#: ``report(stage, fraction, message)``: stage is one of STAGES, fraction in [0, 1].
Reporter = Callable[[str, float, str], None]
STAGES = ("analyse", "design", "render", "filter", "certify", "repair", "save", "simulate", "export")


def _silent(stage: str, fraction: float, message: str) -> None:
    """The default reporter: says nothing."""


@contextlib.contextmanager
def _timed(timings: dict[str, float], stage: str) -> Iterator[None]:
    started = time.perf_counter()
    try:
        yield
    finally:
        timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - started


#: Rounds of repair after a failed certificate: each lengthens up to three actions and flies the
#: whole show again.
MAX_REPAIR_ROUNDS = 2


def _rank(version: ShowVersion) -> tuple:
    """Better versions sort first: safe to fly, then on the beat, then fewer violations."""
    report = version.report
    return (not report.safe, not report.on_beat, report.violation_count)


def build_version(number: int, choreography: Choreography, analysis: MusicAnalysis,
                  config: SwarmConfig, note: str = "", report: Reporter = _silent,
                  timings: dict[str, float] | None = None,
                  max_repairs: int = MAX_REPAIR_ROUNDS) -> ShowVersion:
    """Render the design with its take-off and landing, filter and certify it; when the
    certificate fails, let the motion stage repair what it owns (more beats for the actions
    behind the findings) and fly it again, at most ``max_repairs`` times. The best version is
    kept, with every repair that made it and why (``ShowVersion.repairs``). ``timings`` (if
    given) receives seconds per stage."""
    timings = timings if timings is not None else {}
    best = _fly(number, choreography, analysis, config, note, report, timings)
    repairs: list[str] = []
    current = best
    for round_ in range(max_repairs):
        if current.report.certified:
            break
        fixed = motion.repair(current.choreography, current.report.violations, analysis, config)
        if fixed is None:
            break
        for line in fixed.notes:
            report("repair", (round_ + 1) / (max_repairs + 1), line)
        current = _fly(number, fixed.choreography, analysis, config, note, report, timings)
        repairs += fixed.notes
        if _rank(current) < _rank(best):
            best = dataclasses.replace(current, repairs=tuple(repairs))
    return best


def _fly(number: int, choreography: Choreography, analysis: MusicAnalysis, config: SwarmConfig,
         note: str, report: Reporter, timings: dict[str, float]) -> ShowVersion:
    """Render with take-off and landing, filter and certify, once."""
    LightStyle.from_dict(choreography.lights)  # a bad light setting is an input error, now
    with _timed(timings, "render"):
        report("render", 0.0, "rendering reference trajectories")
        reference = motion.ground_to_ground(motion.render(choreography, analysis, config), config)
        report("render", 1.0, f"{reference.n_drones} drones, {reference.duration:.1f} s from the "
                              f"ground back to the ground")
    with _timed(timings, "filter"):
        report("filter", 0.0, "safety filter")
        trajectories = safety.filter_reference(
            reference, config,
            progress=lambda step, total: report("filter", step / max(total, 1), f"step {step}/{total}"))
    with _timed(timings, "certify"):
        report("certify", 0.0, "independent certificate")
        certificate = safety.certify(trajectories, config, reference)
        report("certify", 1.0, certificate.verdict())
    return ShowVersion(number=number, choreography=choreography, reference=reference,
                       trajectories=trajectories, report=certificate, note=note, created=now_iso())


def analyse_song(song: Path, beats: str = "track", report: Reporter = _silent) -> MusicAnalysis:
    report("analyse", 0.0, f"listening to {Path(song).name}")
    analysis = music.analyze(song, beats=beats)
    report("analyse", 1.0, f"{analysis.n_beats} beats at {analysis.tempo_bpm:.0f} BPM, "
                           f"{len(analysis.sections)} sections")
    return analysis


@dataclasses.dataclass(frozen=True)
class _Design:
    """A first design and where it came from."""

    choreography: Choreography
    note: str
    design_version: int | None = None
    session: dict[str, Any] | None = None
    brief: dict[str, Any] | None = None
    #: For a designed show: ask the model again with a request in words (the certificate's
    #: findings); returns the new design, or None when the model changed nothing.
    redesign: Callable[[str], "_Design | None"] | None = None


def safety_request(certificate: Any, analysis: MusicAnalysis) -> str | None:
    """The certificate's findings during the song as a request to the choreographer, in the
    person's words and with the numbers: slower, smaller motions where the show failed. None
    when nothing failed during the song (take-off and landing are the motion stage's)."""
    end = float(analysis.beat_times[-1])
    found = sorted((v for v in certificate.violations if 0.0 <= v.t_start <= end), key=lambda v: v.t_start)
    if not found:
        return None
    start = max(0.0, found[0].t_start - 2.0)
    stop = min(end, max(v.t_end for v in found) + 1.0)
    reasons = "; ".join(v.message for v in found[:3]) + (f"; and {len(found) - 3} more" if len(found) > 3 else "")
    return (f"Make it slower, with smaller motions, between {start:.1f} s and {stop:.1f} s, so "
            f"that it can fly: {reasons}.")


def _certified(number: int, design: _Design, analysis: MusicAnalysis, config: SwarmConfig,
               report: Reporter, timings: dict[str, float]) -> tuple[ShowVersion, _Design]:
    """Fly a design (with the motion stage's repairs); when it still fails and a model made it,
    hand the certificate's findings back to the model once and keep the better of the two. The
    kept version says what was changed and why (``repairs``)."""
    version = build_version(number, design.choreography, analysis, config, note=design.note,
                            report=report, timings=timings)
    request = None if version.report.certified or design.redesign is None else safety_request(version.report, analysis)
    if request is None:
        return version, design
    from swarmgpt.choreo import LLMError

    report("design", 0.0, f"the certificate failed; asking the model: {request}")
    try:
        again = design.redesign(request)
    except (ChoreographyError, LLMError) as exc:
        report("design", 1.0, f"the model could not change it: {str(exc)[:200]}")
        return version, design
    if again is None:
        return version, design
    second = build_version(number, again.choreography, analysis, config, note=again.note,
                           report=report, timings=timings)
    if _rank(second) >= _rank(version):
        report("design", 1.0, "the model's change flew no better; the first design stays")
        return version, design
    said = f"the model redesigned it after the certificate failed, asked: {request}"
    return dataclasses.replace(second, repairs=(said, *second.repairs)), again


def _create(song: Path, config: SwarmConfig, out: Path, beats: str, report: Reporter,
            timings: dict[str, float] | None, design: Callable[[MusicAnalysis], _Design]) -> Show:
    """analyse → design → render → filter → certify → save a new show folder."""
    timings = timings if timings is not None else {}
    with _timed(timings, "analyse"):
        analysis = analyse_song(song, beats, report)
    with _timed(timings, "design"):
        first = design(analysis)
    version, first = _certified(1, first, analysis, config, report, timings)
    version = dataclasses.replace(version, design_version=first.design_version, brief=first.brief)
    with _timed(timings, "save"):
        report("save", 0.0, f"saving {out}")
        show = save_new_show(out, song, analysis, config, version, session=first.session)
        report("save", 1.0, str(out))
    return show


def create_from_file(song: Path, config: SwarmConfig, choreography_path: Path, out: Path,
                     beats: str = "track", report: Reporter = _silent,
                     timings: dict[str, float] | None = None) -> Show:
    """A show from a choreography file (no language model)."""
    def read(analysis: MusicAnalysis) -> _Design:
        return _Design(motion.load_choreography(choreography_path, analysis, config),
                       note=f"choreography file {Path(choreography_path).name}")

    return _create(song, config, out, beats, report, timings, read)


def create_from_choreography(song: Path, config: SwarmConfig, choreography: Any, out: Path,
                             beats: str = "track", report: Reporter = _silent,
                             timings: dict[str, float] | None = None) -> Show:
    """A show from a choreography given as data (a file's parsed JSON), e.g. from the web app:
    its problems are reported as the "choreography"'s, never under a file name."""
    def read(analysis: MusicAnalysis) -> _Design:
        return _Design(motion.parse_choreography(choreography, analysis, config),
                       note="choreography given as data")

    return _create(song, config, out, beats, report, timings, read)


def _attempt_reporter(report: Reporter) -> Callable[[Any, int], None]:
    """Tell the reporter about every answer as it arrives: what the model got wrong, and when a
    part is done."""
    def on_attempt(attempt: Any, n_parts: int) -> None:
        if attempt.problems:
            report("design", attempt.part / n_parts,
                   f"part {attempt.part + 1}/{n_parts}: corrected — " + "; ".join(attempt.problems[:3]))
        else:
            report("design", (attempt.part + 1) / n_parts, f"part {attempt.part + 1}/{n_parts} designed")
    return on_attempt


def _report_design(result: Any, report: Reporter) -> None:
    brief = result.brief
    met = sum(t["ok"] for t in brief.get("targets", []))
    asked = f", brief {met}/{len(brief['targets'])} met" if brief.get("targets") else ""
    report("design", 1.0, f"{len(result.choreography.actions) or len(result.choreography.waypoints)} "
                          f"{result.choreography.modality} in {result.seconds:.1f} s, "
                          f"{result.corrections} correction(s){asked}")
    for note in brief.get("notes", []):
        report("design", 1.0, note)


def _redesigner(session: Any, backend: Any, note: str, report: Reporter) -> Callable[[str], _Design | None]:
    """A redesign step for :func:`_certified`: refine ``session`` with a request in words."""
    from swarmgpt import choreo

    def redesign(request: str) -> _Design | None:
        result = choreo.refine(session, request, backend, on_attempt=_attempt_reporter(report))
        _report_design(result, report)
        if not result.changed:
            return None
        return _Design(result.choreography, note, result.version, result.session.to_dict(), result.brief)

    return redesign


def create_from_prompt(song: Path, config: SwarmConfig, prompt: str, out: Path, llm: str = "local",
                       model: str | None = None, modality: str = "primitives", seed: int = 0,
                       beats: str = "track", report: Reporter = _silent,
                       timings: dict[str, float] | None = None) -> Show:
    """A show designed by a language model from ``prompt`` (``llm``: "local", a URL or a GGUF)."""
    from swarmgpt import choreo

    def ask(analysis: MusicAnalysis) -> _Design:
        report("design", 0.0, f"asking the model ({llm}) for a {modality} design")
        backend = choreo.backend_from_spec(llm, model)
        result = choreo.design(analysis, config, prompt, backend, modality=modality, seed=seed,
                               on_attempt=_attempt_reporter(report))
        _report_design(result, report)
        return _Design(result.choreography, f"design: {prompt}", result.version,
                       result.session.to_dict(), result.brief,
                       redesign=_redesigner(result.session, backend, f"design: {prompt}", report))

    return _create(song, config, out, beats, report, timings, ask)


def refine_show(folder: Path, message: str, llm: str = "local", model: str | None = None,
                report: Reporter = _silent, timings: dict[str, float] | None = None) -> Show:
    """A new version of a saved show, changed as ``message`` asks; the current version stays
    when the model's answer does not validate (``DesignFailed`` is raised). When the words ask
    for nothing the design can change (or the answer equals the current design), no version is
    added: the show comes back as it was, its ``current.brief`` saying why (``changed`` False)."""
    from swarmgpt import choreo

    timings = timings if timings is not None else {}
    show = load_show(folder)
    if show.session is None:
        raise ShowError(f"{folder}: this show was made from a choreography file; "
                        "refining needs a show designed from a prompt")
    session = choreo.DesignSession.from_dict(show.session)
    if show.current.design_version is not None:
        session.revert(show.current.design_version)

    backend = choreo.backend_from_spec(llm, model)
    with _timed(timings, "design"):
        report("design", 0.0, f"refining: {message}")
        try:
            result = choreo.refine(session, message, backend, on_attempt=_attempt_reporter(report))
        except choreo.DesignFailed:
            save_session(show, session.to_dict())  # the failed exchange stays in the conversation
            raise
        _report_design(result, report)
    if not result.changed:
        # Nothing to fly differently: no new version poses as one; the conversation is kept.
        save_session(show, session.to_dict())
        report("save", 1.0, f"nothing changed: version {show.current.number} stays current")
        return dataclasses.replace(show, current=dataclasses.replace(show.current, brief=result.brief))

    note = f"refine: {message}"
    design = _Design(result.choreography, note, result.version, result.session.to_dict(), result.brief,
                     redesign=_redesigner(result.session, backend, note, report))
    version, design = _certified(next_version_number(show), design, show.analysis, show.config,
                                 report, timings)
    version = dataclasses.replace(version, design_version=design.design_version, brief=design.brief)
    show = add_version(show, version, session=design.session)
    report("save", 1.0, f"version {version.number}")
    return show


def simulate_show(folder: Path, version: int | None = None, report: Reporter = _silent) -> Any:
    """Fly the show's trajectories in crazyflow; the states and a summary are saved beside the
    version (``simulation.npz`` with ``t (T,)``, ``pos``/``vel (N, T, 3)``; ``simulation.json``)."""
    from swarmgpt import sim

    show = load_show(folder, version)
    report("simulate", 0.0, f"crazyflow, {show.config.n_drones} drones")
    result = sim.simulate(show.current.trajectories, show.config,
                          progress=lambda fraction, message: report("simulate", fraction, message))
    save_version_extra(show, "simulation.npz", {"t": result.t, "pos": result.pos, "vel": result.vel})
    save_version_extra(show, "simulation.json", json.dumps(result.summary(), indent=1) + "\n")
    report("simulate", 1.0, f"tracking error {result.error_overall_mean_m * 100:.1f} cm mean, "
                            f"{len(result.contacts)} contacts")
    return result


@dataclasses.dataclass(frozen=True)
class ExportResult:
    """What :func:`export_show` wrote, and the certificate of the Crazyflie polynomials (the
    fitted pieces are flown, not the samples, so they are certified on their own)."""

    folder: Path
    files: dict[str, list[Path]]
    polynomial_report: Any | None  # SafetyReport of the crazyswarm CSVs, when written


def show_lights(show: Show, overrides: dict[str, Any] | None = None, rate_hz: float = 25.0) -> LightTrack:
    """The show's LED track: made from the music with the choreography's light settings, and
    ``overrides`` (LightStyle field names) on top."""
    style = LightStyle.from_dict({**show.current.choreography.lights, **(overrides or {})})
    return light_track(show.analysis, show.config.n_drones, rate_hz, style=style)


#: Exports that real drones fly: never written for a show the certificate did not pass.
FLIGHT_FORMATS = ("crazyswarm", "skyc", "setpoints")


def refuse_unsafe_flight(show: Show, formats: tuple[str, ...] | list[str]) -> None:
    """Raise :class:`ShowError` when flight files are asked of a show that is not safe to fly,
    naming what the certificate found."""
    asked = [f for f in formats if f in FLIGHT_FORMATS]
    certificate = show.current.report
    if not asked or certificate.safe:
        return
    found = "; ".join(v.message for v in certificate.flight_violations[:3])
    raise ShowError(f"{show.folder}: version {show.current.number} is NOT SAFE to fly, so no "
                    f"{', '.join(asked)} files are written ({found}); the video and light "
                    "exports still work for a look at it")


def export_show(folder: Path, formats: tuple[str, ...] | list[str], out: Path | None = None,
                version: int | None = None, report: Reporter = _silent,
                light_overrides: dict[str, Any] | None = None, title: str | None = None) -> ExportResult:
    """Write the exports of a saved show into ``out`` (default ``FOLDER/exports``);
    ``light_overrides`` change the light settings for this export; ``title`` (default the
    song's) names the show in the video and the .skyc."""
    from swarmgpt import export
    from swarmgpt.export import crazyswarm

    show = load_show(folder, version)
    refuse_unsafe_flight(show, formats)
    out = Path(out) if out is not None else show.folder / "exports"
    files = export.export_all(out, show.current.trajectories, show.config, analysis=show.analysis,
                              lights=show_lights(show, light_overrides),
                              audio_path=show.song, formats=formats, title=title or show.title,
                              progress=lambda fraction, message: report("export", fraction, message))
    polynomial_report = None
    if "crazyswarm" in files:
        report("certify", 0.0, "certifying the fitted Crazyflie polynomials")
        flown = crazyswarm.as_trajectories(out / "crazyswarm", show.current.trajectories)
        polynomial_report = safety.certify(flown, show.config, show.current.reference)
        write_atomic(out / "crazyswarm" / "certificate.json",
                     json.dumps(polynomial_report.to_dict(), indent=1) + "\n")
        report("certify", 1.0, f"Crazyflie polynomials: {polynomial_report.verdict()}, min scaled distance "
                               f"{polynomial_report.min_scaled_distance:.3f}")
    return ExportResult(out, files, polynomial_report)


def recertify(folder: Path, version: int | None = None) -> tuple[Show, Any]:
    """Load a saved show and certify its saved trajectories again (independently)."""
    show = load_show(folder, version)
    certificate = safety.certify(show.current.trajectories, show.config, show.current.reference)
    return show, certificate


def next_version_number(show: Show) -> int:
    return max(e["version"] for e in show.versions) + 1


