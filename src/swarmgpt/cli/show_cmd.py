"""``swarmgpt create`` and ``swarmgpt check``: build a certified show folder, re-certify one."""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Optional, Sequence

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from swarmgpt.config import load_config
from swarmgpt.errors import SwarmGPTError
from swarmgpt.web.library import record_exports

if TYPE_CHECKING:  # the stages import JAX and librosa: keep `--help` fast
    from swarmgpt.safety.types import SafetyReport
    from swarmgpt.show import Show

console = Console(stderr=True)
STRICT_HELP = "Fail (exit 3) when the show is safe to fly but some drone misses a beat."


@contextlib.contextmanager
def stage_progress() -> Iterator:
    """A rich progress display with one bar per pipeline stage; yields a ``Reporter``."""
    with Progress(TextColumn("[bold]{task.fields[stage]:<8}"), BarColumn(),
                  TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(),
                  TextColumn("{task.description}"), console=console, transient=False) as bars:
        tasks: dict[str, int] = {}

        def report(stage: str, fraction: float, message: str) -> None:
            if stage not in tasks:
                tasks[stage] = bars.add_task(message, total=1.0, stage=stage)
            bars.update(tasks[stage], completed=min(max(fraction, 0.0), 1.0), description=message)

        yield report


def save_preview(show: Show, report) -> None:
    """Write the web app's 3-D preview of the show's current version (as just saved) into its
    folder now, so that `swarmgpt serve` opens the show at once (a big show's takes seconds)."""
    from swarmgpt.web import preview

    report("preview", 0.0, "preparing the web preview")
    data, _, _ = preview.stored_preview(show.folder, loaded=show)
    preview.stored_summary(show.folder, loaded=show)
    report("preview", 1.0, f"web preview ready ({len(data) / 1e6:.2f} MB)")


def certificate_table(report: SafetyReport, title: str, hints: Sequence[str] = ()) -> Table:
    """The certificate's figures and violations, then the filter's ``hints``: what it changed in
    the design and the likeliest causes of the violations."""
    table = Table(title=title, show_header=False)
    flight = "[bold green]SAFE[/]" if report.safe else "[bold red]NOT SAFE[/]"
    table.add_row("safe to fly", flight + f" (separation, speed, thrust, arena; sampled at "
                                          f"{report.sample_rate_hz:.0f} Hz)")
    from swarmgpt.safety.certify import WAYPOINT_TOLERANCE_M

    missed = report.counts.get("waypoint", 0)
    table.add_row("on the beat", "[green]yes[/]" if report.on_beat else
                  f"[yellow]no[/]: {missed} beat miss{'es' if missed != 1 else ''} over "
                  f"{WAYPOINT_TOLERANCE_M * 100:.0f} cm")
    table.add_row("min scaled distance", f"{report.min_scaled_distance:.3f} (≥ 1 is safe)")
    table.add_row("min distance", f"{report.min_distance_m:.3f} m")
    table.add_row("max speed", f"{report.max_speed_mps:.2f} m/s")
    table.add_row("max acceleration", f"{report.max_acceleration_mps2:.2f} m/s²")
    table.add_row("thrust range", f"{report.min_thrust_mps2:.2f} .. {report.max_thrust_mps2:.2f} m/s²")
    table.add_row("arena overshoot", f"{report.arena_overshoot_m:.3f} m")
    table.add_row("worst beat miss", f"{report.max_waypoint_error_m * 100:.1f} cm")
    table.add_row("mean deviation", f"{report.mean_deviation_m * 100:.1f} cm from the design")
    for name, phase in report.phases.items():
        closest = phase["min_scaled_distance"]
        gap = phase["min_vertical_gap_m"]
        table.add_row(name, f"{phase['start_s']:.2f} .. {phase['end_s']:.2f} s, certified with the show: "
                            f"min scaled distance {'—' if closest is None else f'{closest:.3f}'}, "
                            + ("no drone above another" if gap is None else
                               f"closest stacked pair {gap:.2f} m apart vertically (envelope "
                               f"{phase['vertical_envelope_m']:.2f} m)"))
    for violation in report.violations[:10]:
        table.add_row(f"[red]{violation.kind}[/]", violation.message)
    if len(report.violations) > 10:
        table.add_row("", f"… and {len(report.violations) - 10} more violations")
    for hint in hints:
        table.add_row("[yellow]hint[/]", hint)
    return table


LLM_HELP = ("Language model: 'local' (embedded SmolLM2, offline), an OpenAI-compatible URL "
            "(e.g. http://localhost:11434/v1), or a .gguf file. Default: $OPENAI_BASE_URL if set, "
            "else https://api.openai.com/v1 if $OPENAI_API_KEY is set, else local.")


def exit_for(report: SafetyReport, strict: bool = False) -> None:
    """End the command as the commands' docstrings say: 1 not safe to fly, 3 safe but off the
    beat with ``strict``, else carry on (exit 0)."""
    if not report.safe:
        raise typer.Exit(1)
    if strict and not report.on_beat:
        raise typer.Exit(3)


def default_llm() -> str:
    """The model endpoint when none is given: the environment's, else the embedded model."""
    if os.environ.get("OPENAI_BASE_URL"):
        return os.environ["OPENAI_BASE_URL"]
    if os.environ.get("OPENAI_API_KEY"):
        return "https://api.openai.com/v1"
    return "local"


def brief_table(brief: dict) -> Table:
    """What was asked and what the design gives, per target of the brief, with the numbers."""
    table = Table(title="asked -> got", title_justify="left")
    for column in ("", "target", "where", "asked", "got"):
        table.add_column(column)
    for target in brief.get("targets", []):
        table.add_row("[green]✓[/]" if target["ok"] else "[red]✗[/]", target["name"], target["scope"],
                      target["asked"], target["got"])
    kept = brief.get("unchanged_parts", [])
    if kept:
        same = [u["beats"] for u in kept if u["identical"]]
        moved = [u["beats"] for u in kept if not u["identical"]]
        text = (f"beats {', '.join(same)} identical" if same else "") + (
            f"{'; ' if same else ''}beats {', '.join(moved)} same moves from a new start" if moved else "")
        table.add_row("[green]✓[/]" if not moved else "[yellow]~[/]", "unnamed parts", "", "unchanged", text)
    return table


def print_summary(show: Show, started: float, timings: dict[str, float]) -> None:
    """The closing summary: song, beats, design, asked -> got, certificate figures and time spent."""
    version = show.current
    choreography = version.choreography
    from swarmgpt.safety.hints import filter_notes

    if version.brief is not None:
        console.print(f"[bold]reading[/] {version.brief['reading']}")
        if version.brief.get("targets") or version.brief.get("unchanged_parts"):
            console.print(brief_table(version.brief))
        if not version.brief.get("changed", True):
            console.print(f"[yellow]nothing changed[/]: no new version; version {version.number} stays current")
    hints = filter_notes(version.trajectories, version.report, show.config)
    console.print(certificate_table(version.report, f"{show.folder} · version {version.number}", hints))
    for line in version.repairs:
        console.print(f"[yellow]repaired[/] {line}")
    used = sorted({a.primitive for a in choreography.actions})
    design = (f"{len(choreography.actions)} actions ({', '.join(used)})" if choreography.actions
              else f"{len(choreography.waypoints)} waypoint rows")
    spent = ", ".join(f"{k} {v:.1f} s" for k, v in timings.items())
    console.print(f"song {show.title}: {show.analysis.duration:.0f} s, {show.analysis.n_beats} beats "
                  f"at {show.analysis.tempo_bpm:.0f} BPM · {show.config.n_drones} drones · {design}")
    console.print(f"time {time.perf_counter() - started:.1f} s ({spent})")


def create(
    song: Path = typer.Argument(..., help="The song: WAV, FLAC, OGG or MP3."),
    out: Path = typer.Option(..., "--out", "-o", help="Show folder to write (created or replaced)."),
    prompt: Optional[str] = typer.Option(None, "--prompt", "-p", help="What you want, in words."),
    choreography: Optional[Path] = typer.Option(None, "--choreography", "-c",
                                                help="A choreography JSON file (see README) instead of a prompt."),
    drones: Optional[int] = typer.Option(None, "--drones", "-n", help="Swarm size: a grid layout of N drones, or with --config the size the config must have (its positions are kept)."),
    config: Optional[Path] = typer.Option(None, "--config", help="Swarm config TOML (`swarmgpt config --example`)."),
    modality: str = typer.Option("primitives", "--modality", help="primitives (scales) or waypoints (per-drone points)."),
    llm: Optional[str] = typer.Option(None, "--llm", help=LLM_HELP),
    model: Optional[str] = typer.Option(None, "--model", help="Model name at the --llm URL."),
    seed: int = typer.Option(0, "--seed", help="Seed of the model's sampling: same inputs, same show."),
    beats: str = typer.Option("track", "--beats", help="Beat detection: track (default) or peaks (the paper's)."),
    strict: bool = typer.Option(False, "--strict", help=STRICT_HELP),
) -> None:
    """Make a certified show folder: analyse the song, design (from --prompt) or read (--choreography)
    the choreography, render it, run the safety filter, certify the result and save everything.

    Exit codes: 0 safe to fly (beats missed are listed, not failed), 1 NOT SAFE to fly, 2 bad
    input, 3 safe but missed a beat (only with --strict)."""
    if (prompt is None) == (choreography is None):
        raise SwarmGPTError("create: give exactly one of --prompt TEXT or --choreography FILE")
    if modality not in ("primitives", "waypoints"):
        raise SwarmGPTError(f"create: --modality must be primitives or waypoints, got {modality!r}")
    from swarmgpt import pipeline

    cfg = load_config(config, drones=drones)
    timings: dict[str, float] = {}
    started = time.perf_counter()
    with stage_progress() as report:
        if choreography is not None:
            show = pipeline.create_from_file(song, cfg, choreography, out, beats=beats,
                                             report=report, timings=timings)
        else:
            show = pipeline.create_from_prompt(song, cfg, prompt, out, llm=llm or default_llm(),
                                               model=model, modality=modality, seed=seed,
                                               beats=beats, report=report, timings=timings)
        save_preview(show, report)
    print_summary(show, started, timings)
    exit_for(show.current.report, strict)


def refine(
    folder: Path = typer.Argument(..., help="A show folder designed from a prompt."),
    message: str = typer.Argument(..., help='What to change, in words ("make the chorus faster").'),
    llm: Optional[str] = typer.Option(None, "--llm", help=LLM_HELP),
    model: Optional[str] = typer.Option(None, "--model", help="Model name at the --llm URL."),
    strict: bool = typer.Option(False, "--strict", help=STRICT_HELP),
) -> None:
    """Ask the model for a new version of the show; it becomes current only when it validates.
    The conversation and every version are kept (`swarmgpt history`).

    Exit codes: 0 safe to fly (beats missed are listed, not failed), 1 NOT SAFE to fly, 2 bad
    input, 3 safe but missed a beat (only with --strict)."""
    from swarmgpt import pipeline

    timings: dict[str, float] = {}
    started = time.perf_counter()
    with stage_progress() as report:
        show = pipeline.refine_show(folder, message, llm=llm or default_llm(), model=model,
                                    report=report, timings=timings)
        save_preview(show, report)
    print_summary(show, started, timings)
    exit_for(show.current.report, strict)


def history(
    folder: Path = typer.Argument(..., help="A show folder."),
    version: Optional[int] = typer.Option(None, "--version", help="Make this version current again."),
) -> None:
    """List a show's versions (the current one marked); --version K makes version K current."""
    from swarmgpt.show import load_show, select_version

    show = load_show(folder)
    if version is not None:
        show = select_version(show, version)
    table = Table(title=f"{folder}: versions")
    for column in ("", "version", "created", "how", "modality", "certificate", "min scaled dist."):
        table.add_column(column)
    for entry in show.versions:
        mark = "▶" if entry["version"] == show.current.number else ""
        verdict = "[red]unsafe[/]" if not entry["safe"] else (
            "[green]safe[/]" if entry.get("on_beat", True) else "[green]safe[/], [yellow]beats missed[/]")
        table.add_row(mark, str(entry["version"]), entry["created"], entry["note"], entry["modality"],
                      verdict, f"{entry['min_scaled_distance']:.3f}")
    Console().print(table)


def check(
    folder: Path = typer.Argument(..., help="A show folder written by `swarmgpt create`."),
    as_json: bool = typer.Option(
        False, "--json", help="Print the certificate as one JSON object, with `filter_hints`: the filter's "
                              "own account of what it changed and of why drones collided, where it has one."),
    version: Optional[int] = typer.Option(None, "--version", help="Check this version instead of the current one."),
    strict: bool = typer.Option(False, "--strict", help=STRICT_HELP),
) -> None:
    """Re-certify a saved show from its saved trajectories, independently of the filter. Two
    verdicts: *safe to fly* (separation, speed, acceleration, thrust, arena at every sample) and
    *on the beat* (every drone within 10 cm of its design on every beat).

    Exit codes: 0 safe to fly (beats missed are listed, not failed), 1 NOT SAFE to fly, 2 bad
    input (not a show folder, unreadable files), 3 safe but missed a beat (only with --strict)."""
    from swarmgpt import pipeline
    from swarmgpt.safety.hints import filter_notes

    show, report = pipeline.recertify(folder, version)
    hints = filter_notes(show.current.trajectories, report, show.config)
    if as_json:
        typer.echo(json.dumps({**report.to_dict(), "filter_hints": hints}))
    else:
        Console().print(certificate_table(report, f"{folder} · version {show.current.number}", hints))
    exit_for(report, strict)


def simulate(
    folder: Path = typer.Argument(..., help="A show folder."),
    version: Optional[int] = typer.Option(None, "--version", help="Simulate this version instead of the current one."),
) -> None:
    """Fly the show in the crazyflow simulator; report tracking error and any contact."""
    from swarmgpt import pipeline

    with stage_progress() as report:
        result = pipeline.simulate_show(folder, version, report=report)
    print_simulation(result)
    if result.contacts:
        raise typer.Exit(1)


def print_simulation(result) -> None:
    table = Table(title="crazyflow simulation", show_header=False)
    table.add_row("tracking error", f"{result.error_overall_mean_m * 100:.1f} ± {result.error_overall_std_m * 100:.1f} cm "
                                    f"(max {result.error_overall_max_m * 100:.1f} cm)")
    worst = int(result.error_mean_m.argmax())
    table.add_row("worst drone", f"{worst}: mean {result.error_mean_m[worst] * 100:.1f} cm")
    table.add_row("contacts", "[green]none[/]" if not result.contacts else
                  f"[red]{len(result.contacts)}[/]: " + ", ".join("-".join(p) for p in sorted(result.contact_pairs())))
    for note in result.notes:
        table.add_row("note", note)
    console.print(table)


def export(
    folder: Path = typer.Argument(..., help="A show folder."),
    format: list[str] = typer.Option(["all"], "--format", "-f",
                                     help="crazyswarm, skyc, setpoints, lights, video or all (repeatable)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default FOLDER/exports)."),
    version: Optional[int] = typer.Option(None, "--version", help="Export this version instead of the current one."),
    light: list[str] = typer.Option([], "--light", "-l",
                                    help="A light setting KEY=VALUE (repeatable), e.g. palette=rainbow, "
                                         "flash_strength=0.3, mono_hue=200; see swarmgpt.lights.LightStyle."),
) -> None:
    """Write the show for real drones and people: Crazyswarm2 CSVs (certified again as fitted),
    a Skybrush .skyc, a setpoint table, LED cues, and an MP4 with the song."""
    from swarmgpt import pipeline
    from swarmgpt.export import FORMATS

    formats = list(FORMATS) if "all" in format else format
    with stage_progress() as report:
        result = pipeline.export_show(folder, formats, out, version, report=report,
                                      light_overrides=parse_settings(light, "--light"))
    record_exports(folder, result.folder, version, result.files)
    print_exports(result)
    if result.polynomial_report is not None:
        exit_for(result.polynomial_report)


def parse_settings(pairs: list[str], option: str) -> dict:
    """``["palette=rainbow", "flash_strength=0.3"]`` -> ``{"palette": "rainbow", "flash_strength": 0.3}``
    (values are read as JSON when they parse, else kept as text)."""
    settings = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key.strip():
            raise SwarmGPTError(f"{option} {pair!r}: expected KEY=VALUE")
        try:
            settings[key.strip()] = json.loads(text)
        except ValueError:
            settings[key.strip()] = text
    return settings


def print_exports(result) -> None:
    table = Table(title=f"exports in {result.folder}", show_header=False)
    for name, paths in result.files.items():
        shown = ", ".join(p.name for p in paths[:4]) + (f" … ({len(paths)} files)" if len(paths) > 4 else "")
        table.add_row(name, shown)
    if result.polynomial_report is not None:
        poly = result.polynomial_report
        colour = "green" if poly.safe else "red"
        table.add_row("Crazyflie fit", f"[{colour}]{poly.verdict()}[/], min scaled distance "
                                       f"{poly.min_scaled_distance:.3f}")
    console.print(table)


DEMO_PROMPT = ("A calm, floating opening; build up through the verse; an explosive chorus with "
               "spirals and fast turns; a gentle, slow ending.")


def demo(
    out: Path = typer.Option(Path("shows/demo"), "--out", "-o", help="Show folder to write."),
    drones: int = typer.Option(10, "--drones", "-n", help="Swarm size."),
    llm: Optional[str] = typer.Option(None, "--llm", help=LLM_HELP),
    model: Optional[str] = typer.Option(None, "--model", help="Model name at the --llm URL."),
    prompt: str = typer.Option(DEMO_PROMPT, "--prompt", "-p", help="What the model is asked for."),
) -> None:
    """The whole product on the bundled song: design with the embedded model (no key, no network),
    filter, certify, simulate in crazyflow, and export every format. Prints where to look."""
    from swarmgpt import music, pipeline
    from swarmgpt.export import FORMATS

    song = music.demo_song_path()
    cfg = load_config(drones=drones)
    timings: dict[str, float] = {}
    started = time.perf_counter()
    with stage_progress() as report:
        show = pipeline.create_from_prompt(song, cfg, prompt, out, llm=llm or default_llm(), model=model,
                                           report=report, timings=timings)
        save_preview(show, report)
        stage_started = time.perf_counter()
        simulation = pipeline.simulate_show(out, report=report)
        timings["simulate"] = time.perf_counter() - stage_started
        stage_started = time.perf_counter()
        exports = pipeline.export_show(out, list(FORMATS), report=report)
        record_exports(out, exports.folder, None, exports.files)
        timings["export"] = time.perf_counter() - stage_started
    print_summary(show, started, timings)
    print_simulation(simulation)
    print_exports(exports)
    console.print(f"\n[bold]Look at:[/] {exports.folder / 'show.mp4'} (video with the song), "
                  f"{exports.folder / 'poster.png'}, {out / 'show.json'}; "
                  f"`swarmgpt serve{'' if out.parent == Path('shows') else f' --library {out.parent}'}` "
                  "to watch and refine it in the browser.")
    exit_for(show.current.report)
    if exports.polynomial_report is not None:
        exit_for(exports.polynomial_report)


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
    app.command("create")(create)
    app.command("refine")(refine)
    app.command("history")(history)
    app.command("check")(check)
    app.command("simulate")(simulate)
    app.command("export")(export)
