"""``swarmgpt serve``: the web app (FastAPI + the three.js viewer) on a local port."""

from __future__ import annotations

from pathlib import Path

import typer


def serve(
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on."),
    port: int = typer.Option(8000, "--port", help="Port to listen on."),
    library: Path = typer.Option(
        Path("shows"), "--library",
        help="The show library: a folder of show folders, where `swarmgpt demo` and `swarmgpt "
             "create --out shows/NAME` write by default (created when missing). Given a show "
             "folder, serves the library that holds it."),
    max_upload_mb: float = typer.Option(50.0, "--max-upload-mb", help="Largest song upload accepted, MB."),
    workers: int = typer.Option(2, "--workers", help="Jobs (create/refine) that run at the same time."),
) -> None:
    """Serve the web app: pick or upload a song, design, watch, play in 3-D, refine, download.

    The library is the CLI's: `swarmgpt demo` and `swarmgpt create --out shows/NAME` shows are
    in its list, and a show made in the browser is the folder `shows/NAME` for `swarmgpt check`,
    `refine` and `export`. Interactive API docs at /docs (served locally, work offline).
    """
    import uvicorn

    from swarmgpt.web.app import create_app

    if (library / "show.json").is_file():
        typer.echo(f"{library} is a show folder: serving the library that holds it")
        library = library.resolve().parent
    app = create_app(library, max_upload_bytes=int(max_upload_mb * 1e6), workers=workers)
    typer.echo(f"swarmgpt web app on http://{host}:{port}/  (library: {library.resolve()}; "
               "its shows are the folders the CLI takes: swarmgpt check "
               f"{library}/NAME)")
    uvicorn.run(app, host=host, port=port, log_level="warning")


def register(app: typer.Typer) -> None:
    app.command("serve")(serve)
