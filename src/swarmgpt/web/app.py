"""The FastAPI app behind ``swarmgpt serve``: the page, and an API over the pipeline.

The API adds no show logic of its own: creating, refining and exporting call the same functions
as the CLI (``swarmgpt.pipeline``, ``swarmgpt.show``, ``swarmgpt.export``) on a worker thread
(:mod:`swarmgpt.web.jobs`), and stream their progress as server-sent events. Every error is a
JSON object ``{"detail": "one readable line"}`` with a fitting status code, naming what the
person gave (the field, the action, the uploaded file's name): never a server path, a temporary
name or a traceback (:func:`public_message`).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import gzip
import io
import json
import logging
import re
import threading
import tomllib
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, AsyncIterator, Literal

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field

from swarmgpt import __version__, export, music, pipeline
from swarmgpt.config import SwarmConfig, config_from_dict, load_config
from swarmgpt.errors import SwarmGPTError
from swarmgpt.show import load_show, select_version
from swarmgpt.web import preview
from swarmgpt.web.jobs import Job, JobManager
from swarmgpt.web.library import (AUDIO_TYPES, DEFAULT_MAX_UPLOAD_BYTES, EXPORT_RECORD, EXPORTS,
                                  ConflictError, Library, NotFoundError, RequestError,
                                  TooLargeError, check_show_name, exported_version,
                                  exports_record, record_exports)
from swarmgpt.web.vendor import STATIC_DIR, VENDOR_FILES, package_dir

DEMO_SONG_ID = "demo"
#: Largest show ZIP accepted by the import action, and largest it may unpack to.
DEFAULT_MAX_IMPORT_BYTES = 2_000_000_000
MAX_CONFIG_CHARS = 200_000
#: How often an event stream looks for new events, and sends a keep-alive comment, s.
EVENT_POLL_S = 0.1
KEEPALIVE_S = 15.0
AUDIO_MEDIA_TYPES = {".wav": "audio/wav", ".flac": "audio/flac", ".ogg": "audio/ogg",
                     ".mp3": "audio/mpeg"}
PREVIEW_MEDIA_TYPE = "application/vnd.swarmgpt.preview"
log = logging.getLogger(__name__)
#: An absolute file path inside a message (not the path part of a URL such as http://host/v1).
_ABSOLUTE_PATH = re.compile(r"(?<![\w:/.~-])(?:/[\w.+~@-]+)+/?")


# --- request bodies ------------------------------------------------------------------------

class DesignSettings(BaseModel):
    """Which language model designs, and how."""

    llm: str = Field("local", description="'local' (the embedded model) or the http(s):// URL "
                                          "of an OpenAI-compatible API")
    model: str | None = Field(None, description="model name at that URL")


class CreateShow(DesignSettings):
    name: str = Field(..., description="the show's name in the library")
    seed: int = Field(0, ge=0, description="seed: the same inputs and seed give the same show")
    song: str = Field(..., description="'demo' or an id returned by POST /api/songs")
    prompt: str = Field("", max_length=4000, description="what the show should look like")
    choreography: dict[str, Any] | None = Field(
        None, description="a choreography file's content, designed elsewhere (no model is asked)")
    drones: int | None = Field(None, ge=1, le=1000, description="swarm size on a grid layout")
    config_toml: str | None = Field(None, description="a swarm config file's text "
                                                      "(`swarmgpt config --example`)")
    modality: Literal["primitives", "waypoints"] = "primitives"
    beats: Literal["track", "peaks"] = "track"


class Refine(DesignSettings):
    message: str = Field(..., min_length=1, max_length=4000,
                         description="what to change (\"higher\", \"less circling\")")


class Rename(BaseModel):
    name: str


class Export(BaseModel):
    formats: list[str] = Field(list(export.FORMATS), description=f"any of {', '.join(export.FORMATS)}")


# --- helpers -------------------------------------------------------------------------------

def public_message(text: str, library_root: Path, aliases: dict[str, str] | None = None) -> str:
    """``text`` as the person may read it: what they gave instead of where the server keeps it.

    ``aliases`` first (a stored song's path becomes its uploaded file's name); then a path inside
    the library becomes the show's folder name (``shows/NAME`` in the CLI is ``NAME`` here); any
    other absolute path becomes its last part.
    """
    for path, name in sorted((aliases or {}).items(), key=lambda item: -len(item[0])):
        text = text.replace(path, name)
    root = str(library_root)
    text = text.replace(root + "/", "").replace(root, "the library")
    return _ABSOLUTE_PATH.sub(lambda match: Path(match.group(0)).name or "/", text)


def check_llm(spec: str) -> str:
    """Only the embedded model or a URL: a browser must not name files on the server."""
    if spec == "local" or spec.startswith(("http://", "https://")):
        return spec
    raise RequestError(f"model endpoint {spec!r}: use 'local' or an http(s):// URL")


def swarm_config(request: CreateShow) -> SwarmConfig:
    if request.config_toml is None:
        return load_config(None, drones=request.drones)
    if len(request.config_toml) > MAX_CONFIG_CHARS:
        raise RequestError(f"config file: longer than {MAX_CONFIG_CHARS} characters")
    try:
        data = tomllib.loads(request.config_toml)
    except tomllib.TOMLDecodeError as exc:
        raise RequestError(f"config file: not valid TOML ({exc})") from None
    return config_from_dict(data, drones=request.drones, source="config file")


def bundled_songs() -> list[dict[str, Any]]:
    path = music.demo_song_path()
    return [{"id": DEMO_SONG_ID, "name": f"demo song ({path.name})", "bytes": path.stat().st_size}]


def show_summary(name: str, folder: Path, busy: Job | None) -> dict[str, Any]:
    """A show for the page (:func:`preview.stored_summary`: built once per state of the
    folder), with its name in the library and the job it is busy with."""
    return {"name": name, "folder": name, **preview.stored_summary(folder),
            "busy": busy.summary() if busy else None}


def song_file_of(folder: Path) -> Path:
    """The show's song, from its manifest alone (loading a big show takes seconds)."""
    try:
        song = (folder / json.loads((folder / "show.json").read_text())["song"]).resolve()
        if song.parent == folder.resolve() and song.is_file():
            return song
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return load_show(folder).song  # says what is wrong with the folder


def visible_files(folder: Path) -> list[Path]:
    """Files under ``folder``, relative to it, without hidden (temporary) ones."""
    if not folder.is_dir():
        return []
    return [path.relative_to(folder) for path in sorted(folder.rglob("*")) if path.is_file()
            and not any(part.startswith(".") for part in path.relative_to(folder).parts)]


def zip_folder(folder: Path, root: str) -> Response:
    """``folder`` as a ZIP download whose entries sit under ``root/``."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for relative in visible_files(folder):
            archive.write(folder / relative, Path(root) / relative)
    return Response(buffer.getvalue(), media_type="application/zip",
                    headers={"Content-Disposition": f'attachment; filename="{root}.zip"'})


class PreviewCache:
    """Compressed previews (``swarmgpt.preview/2``) of show versions, built once per version.

    Each version keeps its preview as a hidden file (:func:`preview.stored_preview`, which the
    CLI writes when it saves a version); this cache keeps the last few in memory too, builds
    one preview once when two pages ask at once, and builds those of shows saved without one
    (by an earlier swarmgpt, or copied in) in the background, one at a time, once the library
    is listed (:meth:`warm`). Jobs build the preview of the version they make.
    """

    def __init__(self, size: int = 8):
        self.size = size
        self._entries: collections.OrderedDict[str, bytes] = collections.OrderedDict()
        self._lock = threading.Lock()
        self._building: dict[str, threading.Lock] = {}
        self._queued: set[str] = set()
        self._warming = ThreadPoolExecutor(max_workers=1, thread_name_prefix="swarmgpt-preview")

    def warm(self, folder: Path) -> None:
        """Build the current version's preview in the background unless it is there already."""
        try:
            vdir, key, _ = preview.locate(folder, None)
        except (SwarmGPTError, OSError, ValueError, KeyError, TypeError):
            return  # a damaged folder: opening it says what is wrong
        with self._lock:
            if key in self._entries or key in self._queued or preview.stored_path(vdir, key).is_file():
                return
            self._queued.add(key)
        self._warming.submit(self._warm, folder, key)

    def _warm(self, folder: Path, key: str) -> None:
        try:
            self.get(folder)
        except Exception as exc:  # changed or removed meanwhile: opening it reports that
            log.info("preview of %s not built ahead: %s", folder, exc)
        finally:
            with self._lock:
                self._queued.discard(key)

    def shutdown(self) -> None:
        self._warming.shutdown(wait=True, cancel_futures=True)

    def get(self, folder: Path, version: int | None = None) -> tuple[bytes, str, int]:
        """(gzip-compressed preview, its key, the version number)."""
        _, key, number = preview.locate(folder, version)
        with self._lock:
            if key in self._entries:
                self._entries.move_to_end(key)
                return self._entries[key], key, number
            building = self._building.setdefault(key, threading.Lock())
        with building:  # two pages asking at once build it once
            data, key, number = preview.stored_preview(folder, number)
        with self._lock:
            self._building.pop(key, None)
            self._entries[key] = data
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)
        return data, key, number


def _sse(event: dict[str, Any]) -> str:
    return f"id: {event['seq']}\ndata: {json.dumps(event)}\n\n"


# --- the app -------------------------------------------------------------------------------

def create_app(library_dir: str | Path, max_upload_bytes: int = DEFAULT_MAX_UPLOAD_BYTES,
               workers: int = 2, max_import_bytes: int = DEFAULT_MAX_IMPORT_BYTES) -> FastAPI:
    """The web app over the show library in ``library_dir`` (created when missing).

    Args:
        library_dir: where shows live (the CLI's ``shows/`` by default) and uploaded songs.
        max_upload_bytes: largest song upload accepted.
        workers: jobs that run at the same time; more wait in a queue.
        max_import_bytes: largest show ZIP the import action accepts.
    """
    library = Library(library_dir, max_upload_bytes)

    def public(text: str, aliases: dict[str, str] | None = None) -> str:
        return public_message(text, library.root, aliases)

    jobs = JobManager(workers, public=public)
    previews = PreviewCache()

    @contextlib.asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        jobs.shutdown()
        previews.shutdown()

    app = FastAPI(title="swarmgpt", version=__version__, lifespan=lifespan, docs_url=None,
                  redoc_url=None,
                  description="Turn a song and a few sentences into a safe drone-swarm show. "
                              "Long jobs return a job id; follow GET /api/jobs/{id}/events.")
    app.state.library = library
    app.state.jobs = jobs

    @app.exception_handler(SwarmGPTError)
    async def _input_error(_: Request, exc: SwarmGPTError) -> JSONResponse:
        return JSONResponse({"detail": public(str(exc))}, status_code=getattr(exc, "status", 400))

    @app.exception_handler(RequestValidationError)
    async def _invalid_request(_: Request, exc: RequestValidationError) -> JSONResponse:
        lines = [f"{'.'.join(str(p) for p in e['loc'] if p != 'body')}: {e['msg']}"
                 for e in exc.errors()]
        return JSONResponse({"detail": "; ".join(lines)}, status_code=422)

    @app.exception_handler(Exception)
    async def _bug(request: Request, exc: Exception) -> JSONResponse:
        log.error("%s %s failed", request.method, request.url.path, exc_info=exc)
        return JSONResponse({"detail": f"{request.method} {request.url.path}: internal error "
                                       f"({type(exc).__name__}); this is a bug in swarmgpt, the "
                                       "server's log has the details"}, status_code=500)

    # --- page and assets ---------------------------------------------------------------

    @app.get("/", include_in_schema=False)
    def page() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.get("/vendor/{package}/{path:path}", include_in_schema=False)
    def vendor(package: str, path: str) -> FileResponse:
        if path not in VENDOR_FILES.get(package, ()):
            raise NotFoundError(f"/vendor/{package}/{path}: not a served file")
        folder = package_dir(package)
        if folder is None:
            raise NotFoundError(f"{package} is not installed: run scripts/setup.sh "
                                "(it runs `npm install` in web/)")
        media = {".js": "text/javascript", ".css": "text/css", ".png": "image/png"}
        return FileResponse(folder / path, media_type=media[Path(path).suffix])

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        # Swagger UI from our own server: the docs work offline.
        return get_swagger_ui_html(openapi_url=app.openapi_url, title="swarmgpt API",
                                   swagger_js_url="/vendor/swagger-ui/swagger-ui-bundle.js",
                                   swagger_css_url="/vendor/swagger-ui/swagger-ui.css",
                                   swagger_favicon_url="/vendor/swagger-ui/favicon-32x32.png")

    # --- songs -------------------------------------------------------------------------

    @app.get("/api/songs", tags=["songs"], summary="Bundled and uploaded songs")
    def list_songs() -> dict[str, Any]:
        return {"bundled": bundled_songs(), "uploaded": library.uploaded_songs(),
                "max_upload_bytes": library.max_upload_bytes, "types": list(AUDIO_TYPES)}

    @app.post("/api/songs", tags=["songs"], summary="Upload a song (multipart field 'file')",
              openapi_extra={"requestBody": {"required": True, "content": {"multipart/form-data": {
                  "schema": {"type": "object", "required": ["file"],
                             "properties": {"file": {"type": "string", "format": "binary"}}}}}}})
    async def upload_song(request: Request) -> dict[str, Any]:
        # Refuse an announced oversize body before reading it (multipart adds a little framing).
        declared = int(request.headers.get("content-length") or 0)
        if declared > library.max_upload_bytes + 64 * 1024:
            raise TooLargeError(f"upload: {declared / 1e6:.1f} MB is larger than the limit of "
                                f"{library.max_upload_bytes / 1e6:.1f} MB")
        form = await request.form(max_files=1, max_fields=4)
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise RequestError("upload: send the song as the multipart field 'file'")
        return await asyncio.to_thread(library.save_upload, upload.file, upload.filename or "")

    def song_file(song_id: str) -> tuple[Path, dict[str, str]]:
        """The song's file, and what to call that file in messages (the uploaded name)."""
        if song_id == DEMO_SONG_ID:
            path = music.demo_song_path()
            return path, {str(path): path.name}
        path = library.song_path(song_id)
        return path, {str(path): library.song_name(song_id)}

    def build_preview(folder: Path, report: Any) -> None:
        """A job's last step: the new version's preview, so the page opens it at once."""
        report("preview", 0.0, "preparing the 3-D preview")
        data, _, _ = previews.get(folder)
        report("preview", 1.0, f"preview ready ({len(data) / 1e6:.2f} MB)")

    # --- jobs ----------------------------------------------------------------------------

    @app.post("/api/shows", tags=["shows"], status_code=202,
              summary="Create a show (a job: analysis, design, filter, certificate, save)")
    def create_show(body: CreateShow) -> dict[str, Any]:
        folder = library.show_folder(body.name, must_exist=False)
        song, aliases = song_file(body.song)
        config = swarm_config(body)
        llm = check_llm(body.llm)
        if body.choreography is None and not body.prompt.strip():
            raise RequestError("create: say what you want (prompt), or give a choreography")

        def work(report: Any) -> dict[str, Any]:
            if body.choreography is not None:
                show = pipeline.create_from_choreography(song, config, body.choreography, folder,
                                                         beats=body.beats, report=report)
            else:
                show = pipeline.create_from_prompt(song, config, body.prompt, folder, llm=llm,
                                                   model=body.model, modality=body.modality,
                                                   seed=body.seed, beats=body.beats, report=report)
            build_preview(folder, report)
            return {"show": body.name, "version": show.current.number,
                    "safe": show.current.report.safe, "on_beat": show.current.report.on_beat}

        return jobs.submit("create", body.name, work, aliases).summary()

    @app.post("/api/shows/{name}/refine", tags=["shows"], status_code=202,
              summary="Refine the current version in words (a job)")
    def refine(name: str, body: Refine) -> dict[str, Any]:
        folder = library.show_folder(name)
        llm = check_llm(body.llm)

        def work(report: Any) -> dict[str, Any]:
            show = pipeline.refine_show(folder, body.message, llm=llm, model=body.model,
                                        report=report)
            build_preview(folder, report)
            return {"show": name, "version": show.current.number, "safe": show.current.report.safe,
                    "on_beat": show.current.report.on_beat}

        return jobs.submit("refine", name, work).summary()

    @app.get("/api/jobs", tags=["jobs"], summary="Every job since the server started")
    def list_jobs() -> list[dict[str, Any]]:
        return [job.summary() for job in jobs.jobs()]

    @app.get("/api/jobs/{job_id}", tags=["jobs"], summary="A job's state and result")
    def get_job(job_id: str) -> dict[str, Any]:
        return jobs.get(job_id).summary()

    @app.post("/api/jobs/{job_id}/cancel", tags=["jobs"], summary="Cancel a job")
    def cancel_job(job_id: str) -> dict[str, Any]:
        return jobs.cancel(job_id).summary()

    @app.get("/api/jobs/{job_id}/events", tags=["jobs"],
             summary="The job's progress as server-sent events (resumes after Last-Event-ID)",
             response_class=StreamingResponse)
    async def job_events(job_id: str, request: Request) -> StreamingResponse:
        job = jobs.get(job_id)
        try:
            start = int(request.headers.get("last-event-id") or 0)
        except ValueError:
            raise RequestError("Last-Event-ID: expected an event number") from None

        async def stream() -> AsyncIterator[str]:
            seen, quiet = start, 0.0
            while True:
                for event in job.events_after(seen):
                    seen = event["seq"]
                    quiet = 0.0
                    yield _sse(event)
                if job.finished and not job.events_after(seen):
                    return
                if await request.is_disconnected():
                    return
                await asyncio.sleep(EVENT_POLL_S)
                quiet += EVENT_POLL_S
                if quiet >= KEEPALIVE_S:
                    quiet = 0.0
                    yield ": keep-alive\n\n"

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache"})

    # --- the library ---------------------------------------------------------------------

    @app.get("/api/shows", tags=["shows"], summary="The saved shows")
    def list_shows() -> list[dict[str, Any]]:
        out = []
        for name in library.show_names():
            busy = jobs.busy_with(name) is not None
            try:
                manifest = json.loads((library.show_folder(name) / "show.json").read_text())
                current = next((v for v in manifest["versions"]
                                if v["version"] == manifest["current_version"]), {})
                out.append({"name": name, "versions": len(manifest["versions"]),
                            "current_version": manifest["current_version"],
                            "safe": current.get("safe"), "on_beat": current.get("on_beat"),
                            "busy": busy})
                if not busy:  # a job builds its own version's preview
                    previews.warm(library.show_folder(name))
            except (OSError, ValueError, KeyError, TypeError, AttributeError):
                # One damaged folder must not hide the others; opening it says what is wrong.
                out.append({"name": name, "versions": 0, "current_version": None, "safe": None,
                            "on_beat": None, "busy": busy, "unreadable": True})
        return out

    @app.get("/api/shows/{name}", tags=["shows"],
             summary="A show: versions, conversation, current certificate")
    def get_show(name: str) -> dict[str, Any]:
        return show_summary(name, library.show_folder(name), jobs.busy_with(name))

    def idle_folder(name: str) -> Path:
        folder = library.show_folder(name)
        busy = jobs.busy_with(name)
        if busy is not None:
            raise ConflictError(f"show {name!r}: busy with {busy.kind} job {busy.id}")
        return folder

    @app.patch("/api/shows/{name}", tags=["shows"], summary="Rename a show")
    def rename_show(name: str, body: Rename) -> dict[str, Any]:
        idle_folder(name)
        check_show_name(body.name)
        library.rename(name, body.name)
        return {"name": body.name}

    @app.delete("/api/shows/{name}", tags=["shows"], summary="Delete a show")
    def delete_show(name: str) -> dict[str, Any]:
        idle_folder(name)
        library.delete(name)
        return {"deleted": name}

    @app.post("/api/shows/{name}/versions/{number}/select", tags=["shows"],
              summary="Make an earlier version current again")
    def choose_version(name: str, number: int) -> dict[str, Any]:
        folder = idle_folder(name)
        select_version(load_show(folder), number)
        return show_summary(name, folder, None)

    @app.post("/api/shows/import", tags=["shows"],
              summary="Import a show folder sent as a ZIP (multipart field 'file'; 'name' optional)",
              openapi_extra={"requestBody": {"required": True, "content": {"multipart/form-data": {
                  "schema": {"type": "object", "required": ["file"],
                             "properties": {"file": {"type": "string", "format": "binary"},
                                            "name": {"type": "string"}}}}}}})
    async def import_show(request: Request) -> dict[str, Any]:
        form = await request.form(max_files=1, max_fields=4,
                                  max_part_size=max_import_bytes + 1024)
        upload, name = form.get("file"), form.get("name")
        if upload is None or isinstance(upload, str):
            raise RequestError("import: send the show folder's ZIP as the multipart field 'file'")
        if name is not None and not isinstance(name, str):
            raise RequestError("import: 'name' must be text")
        chosen = await asyncio.to_thread(library.import_zip, upload.file, upload.filename or "",
                                         check_show_name(name) if name else None, max_import_bytes)
        return show_summary(chosen, library.show_folder(chosen), None)

    @app.get("/api/shows/{name}/preview", tags=["shows"], response_class=Response,
             summary="What the 3-D viewer draws: swarmgpt.preview/2, a compact binary (see "
                     "swarmgpt.web.preview), gzip-compressed, cached per version (ETag)")
    def show_preview(name: str, request: Request, version: int | None = None) -> Response:
        data, key, number = previews.get(library.show_folder(name), version)
        headers = {"ETag": f'"{key}"', "Cache-Control": "private, no-cache",
                   "X-Show-Version": str(number), "Vary": "Accept-Encoding"}
        if request.headers.get("if-none-match") == f'"{key}"':
            return Response(status_code=304, headers=headers)
        if "gzip" in request.headers.get("accept-encoding", ""):
            return Response(data, media_type=PREVIEW_MEDIA_TYPE,
                            headers={**headers, "Content-Encoding": "gzip"})
        return Response(gzip.decompress(data), media_type=PREVIEW_MEDIA_TYPE, headers=headers)

    @app.get("/api/shows/{name}/song", tags=["shows"], summary="The show's song (supports Range)")
    def show_song(name: str) -> FileResponse:
        song = song_file_of(library.show_folder(name))
        return FileResponse(song, media_type=AUDIO_MEDIA_TYPES.get(song.suffix.lower()))

    @app.get("/api/shows/{name}/download/show.zip", tags=["exports"],
             summary="The whole show folder as a ZIP")
    def download_show(name: str) -> Response:
        return zip_folder(library.show_folder(name), name)

    @app.post("/api/shows/{name}/export", tags=["exports"], status_code=202,
              summary="Export the current version (a job): Crazyswarm2, Skybrush, tables, video")
    def start_export(name: str, body: Export) -> dict[str, Any]:
        folder = library.show_folder(name)

        def work(report: Any) -> dict[str, Any]:
            number = load_show(folder).current.number
            out = folder / EXPORTS
            # The pipeline's export also certifies the fitted Crazyflie polynomials and uses the
            # show's light settings: the same files, in the same folder, as `swarmgpt export`.
            result = pipeline.export_show(folder, body.formats, out=out, version=number,
                                          report=report, title=name)
            record_exports(folder, out, number, result.files)
            poly = result.polynomial_report
            return {"show": name, "version": number,
                    "files": [str(p) for p in exported_files(out)],
                    "crazyflie_certificate": poly.to_dict() if poly is not None else None}

        return jobs.submit("export", name, work).summary()

    def exported_files(out: Path) -> list[Path]:
        return [p for p in visible_files(out) if p != Path(EXPORT_RECORD)]

    @app.get("/api/shows/{name}/exports", tags=["exports"],
             summary="The exported files (the CLI's and the web's: FOLDER/exports), each with "
                     "the version it is of; `stale` where that is not the current version")
    def list_exports(name: str) -> dict[str, Any]:
        folder = library.show_folder(name)
        _, _, version = preview.locate(folder)
        out = folder / EXPORTS
        record = exports_record(out)
        files = []
        for path in exported_files(out):
            kind, of = exported_version(record, path)
            files.append({"path": str(path), "bytes": (out / path).stat().st_size, "format": kind,
                          "version": of, "stale": of != version})
        return {"version": version, "formats": list(export.FORMATS), "files": files}

    @app.get("/api/shows/{name}/exports.zip", tags=["exports"],
             summary="Every exported file as one ZIP")
    def download_exports(name: str) -> Response:
        out = library.show_folder(name) / EXPORTS
        if not exported_files(out):
            raise NotFoundError(f"show {name!r}: nothing exported yet")
        return zip_folder(out, f"{name}-exports")

    @app.get("/api/shows/{name}/exports/{path:path}", tags=["exports"],
             summary="One exported file")
    def download_export(name: str, path: str) -> FileResponse:
        out = library.show_folder(name) / EXPORTS
        if Path(path) not in visible_files(out):
            raise NotFoundError(f"show {name!r}: no exported file {path!r}")
        return FileResponse(out / path, filename=Path(path).name)

    return app
