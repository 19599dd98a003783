"""``swarmgpt primitives``: the motion-primitive catalogue and its animated gallery;
``swarmgpt validate``: check a choreography file against a song and a swarm."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from swarmgpt.config import load_config
from swarmgpt.errors import ChoreographyError, SwarmGPTError
from swarmgpt.motion.registry import REGISTRY, Param, registry_for


def describe_param(param: Param) -> str:
    """One catalogue line for a parameter: name, range or choices, unit, default."""
    unit = f" {param.unit}" if param.unit else ""
    if param.kind == "enum":
        span = "|".join(param.choices)
    elif param.kind == "bool":
        span = "true|false"
    elif param.kind == "points":
        span = "[[x, y, z], ...]"
    else:
        span = f"{param.minimum:g}..{param.maximum:g}"
    default = "required" if param.required else f"default {str(param.default).lower() if isinstance(param.default, bool) else param.default}"
    return f"{param.name} {span}{unit} ({default})"


def primitives(
    gallery: Optional[Path] = typer.Option(None, "--gallery", help="Write one animated GIF per primitive (10 drones) into this folder."),
    only: Optional[List[str]] = typer.Option(None, "--only", help="With --gallery: draw only these primitives."),
    config: Optional[Path] = typer.Option(None, "--config", help="Swarm TOML whose arena bounds the coordinates; omit for the defaults."),
) -> None:
    """List the motion primitives a choreography can use, with their parameters (SI units)."""
    if gallery is not None:
        from swarmgpt.motion.gallery import write_gallery

        unknown = [name for name in only or [] if name not in REGISTRY]
        if unknown:
            raise SwarmGPTError(f"--only: unknown primitive(s) {', '.join(unknown)} (known: {', '.join(REGISTRY)})")
        console = Console(stderr=True)
        written = write_gallery(gallery, list(only) if only else None, progress=lambda name: console.print(f"drawing {name}"))
        for path in written:
            typer.echo(f"{path} ({path.stat().st_size // 1024} KB)")
        return
    catalogue = registry_for(load_config(config))
    table = Table(title=f"{len(catalogue)} motion primitives")
    table.add_column("primitive", style="bold")
    table.add_column("kind")
    table.add_column("what it does")
    table.add_column("parameters")
    for primitive in catalogue.values():
        drones = f", {primitive.drone_count} drone(s)" if primitive.drone_count else ""
        table.add_row(primitive.name, primitive.kind + drones, primitive.meaning,
                      escape("\n".join(describe_param(p) for p in primitive.params)) or "-")
    Console().print(table)


def _analysis(path: Optional[Path], bpm: Optional[float], duration: Optional[float]):
    """The song's beats: a saved analysis, or a steady synthetic beat grid."""
    import numpy as np

    from swarmgpt.music.types import MusicAnalysis, analysis_from_beats

    if path is not None:
        try:
            return MusicAnalysis.from_json(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SwarmGPTError(f"{path}: no such file") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise SwarmGPTError(f"{path}: not a swarmgpt music analysis ({exc})") from None
    if bpm is None or duration is None:
        raise SwarmGPTError("validate: give --analysis FILE, or both --bpm and --duration for a steady beat")
    if bpm <= 0 or duration <= 0:
        raise SwarmGPTError(f"validate: --bpm and --duration must be positive, got {bpm} and {duration}")
    return analysis_from_beats(np.arange(0.0, duration, 60.0 / bpm), duration=duration)


def validate(
    choreography: Path = typer.Argument(..., help="A choreography JSON file."),
    analysis: Optional[Path] = typer.Option(None, "--analysis", help="The song's analysis JSON (from `swarmgpt analyze`)."),
    bpm: Optional[float] = typer.Option(None, "--bpm", help="Without an analysis: a steady beat at this tempo..."),
    duration: Optional[float] = typer.Option(None, "--duration", help="...for this many seconds."),
    config: Optional[Path] = typer.Option(None, "--config", help="Swarm TOML; omit for the defaults."),
    drones: Optional[int] = typer.Option(None, "--drones", "-n", help="Swarm size: a grid of N drones, or the size the config must have."),
) -> None:
    """Check a choreography: print every problem (exit 2), or what each action asks of the drones."""
    from swarmgpt.motion.validate import implied_limits, load_choreography

    song = _analysis(analysis, bpm, duration)
    swarm = load_config(config, drones=drones)
    try:
        design = load_choreography(choreography, song, swarm)
    except ChoreographyError as exc:
        err = Console(stderr=True)
        err.print(f"[red]{escape(exc.source)}: {len(exc.problems)} problem(s)[/red]")
        for problem in exc.problems:
            err.print(f"  {escape(problem)}", highlight=False, soft_wrap=True)
        raise typer.Exit(2) from None
    out = Console()
    out.print(f"{escape(str(choreography))}: valid ({design.modality})", soft_wrap=True, highlight=False)
    table = Table()
    for column in ("action", "primitive", "drones", "beats", "peak speed", "peak acceleration"):
        table.add_column(column)
    for item in implied_limits(design, song, swarm):
        table.add_row(str(item.index), item.primitive, str(item.drones.size), f"{item.start_beat}..{item.end_beat}",
                      f"{item.peak_speed.max():.2f} / {item.v_max:.2f} m/s",
                      f"{item.peak_acceleration.max():.2f} / {item.a_max:.2f} m/s²")
    out.print(table)


def register(app: typer.Typer) -> None:
    app.command("primitives")(primitives)
    app.command("validate")(validate)
