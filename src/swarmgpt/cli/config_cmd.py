"""``swarmgpt config``: show or check a swarm configuration."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from swarmgpt.config import EXAMPLE_CONFIG, load_config


def config(
    path: Optional[Path] = typer.Argument(None, help="A swarm TOML file to check; omit for the defaults."),
    drones: Optional[int] = typer.Option(None, "--drones", "-n", help="Swarm size: a grid of N drones, or the size the config must have."),
    example: bool = typer.Option(False, "--example", help="Print a commented example config and exit."),
) -> None:
    """Check a swarm config and print what it resolves to (or print an example with --example)."""
    if example:
        typer.echo(EXAMPLE_CONFIG, nl=False)
        return
    cfg = load_config(path, drones=drones)
    table = Table(title=f"swarm config: {path or 'defaults'}", show_header=False)
    table.add_row("drones", str(cfg.n_drones))
    table.add_row("arena", f"{list(cfg.arena.min)} .. {list(cfg.arena.max)} m (floor at z = "
                           f"{cfg.arena.min[2]:g} m; the choreography keeps above "
                           f"{cfg.flight_arena.min[2]:g} m)")
    lo, hi = cfg.ground.min(axis=0), cfg.ground.max(axis=0)
    table.add_row("ground", f"take-off and landing spots x {lo[0]:g}..{hi[0]:g}, y {lo[1]:g}..{hi[1]:g}, "
                            f"z {lo[2]:g}..{hi[2]:g} m"
                            + ("" if cfg.ground_positions is not None else " (below the start layout)"))
    rx, ry, rz = cfg.radii
    table.add_row("envelope radii", f"{list(cfg.radii)} m per drone: centres keep {2 * rx:g} m "
                                    f"side by side, {2 * rz:g} m one above the other")
    table.add_row("v_max / a_max", f"{cfg.limits.v_max} m/s / {cfg.limits.a_max} m/s²")
    table.add_row("thrust", f"{cfg.limits.thrust_min_g} g .. {cfg.limits.thrust_max_g} g")
    table.add_row("filter", f"{cfg.filter.rate_hz} Hz, horizon {cfg.filter.horizon} steps")
    Console().print(table)


def register(app: typer.Typer) -> None:
    app.command("config")(config)
