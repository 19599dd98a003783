"""The web API through FastAPI's TestClient: library, uploads, bad requests, jobs and events.

Shows come from ``handmade_show`` (hand-built trajectories) where the pipeline is not under
test; the create tests run the real pipeline on a rendered click track.
"""

from __future__ import annotations

import io
import json
import time
import zipfile

import numpy as np
import pytest
from fastapi.testclient import TestClient

from ground_shows import save_ground_show
from swarmgpt.show import load_show
from swarmgpt.web import preview
from swarmgpt.web.app import create_app
from test_web_preview import click_song, handmade_show

ROTATE = {"modality": "primitives", "actions": [{"primitive": "rotate", "drones": "all",
                                                 "start_beat": 0, "end_beat": 8,
                                                 "params": {"angle_deg": 90, "axis": "z"}}]}


@pytest.fixture
def library(tmp_path):
    return tmp_path / "library"


@pytest.fixture
def client(library):
    with TestClient(create_app(library, max_upload_bytes=400_000)) as test_client:
        yield test_client


@pytest.fixture
def saved(library, client):
    """A two-version show named 'turn' in the client's library."""
    handmade_show(library / "turn", n_drones=3, versions=2)
    return "turn"


def detail(response):
    return response.json()["detail"]


def preview_of(client, name, version=None):
    """The decoded preview (the test client undoes the gzip of the wire)."""
    response = client.get(f"/api/shows/{name}/preview" + (f"?version={version}" if version else ""))
    assert response.status_code == 200, response.text
    return preview.decode(response.content)


def wav_bytes(tmp_path, seconds=1.0):
    return click_song(tmp_path / "clicks.wav", duration=seconds).read_bytes()


def events_of(client, job_id):
    """Read the job's whole event stream (it ends when the job finishes)."""
    with client.stream("GET", f"/api/jobs/{job_id}/events") as response:
        assert response.headers["content-type"].startswith("text/event-stream")
        body = "".join(response.iter_text())
    return [json.loads(line[len("data: "):]) for line in body.splitlines() if line.startswith("data: ")]


# --- the library -------------------------------------------------------------------------

def test_library_lists_opens_and_previews_a_show(client, saved):
    assert client.get("/api/shows").json() == [
        {"name": "turn", "versions": 2, "current_version": 2, "safe": True, "on_beat": True,
         "busy": False}]
    show = client.get("/api/shows/turn").json()
    assert show["current_version"] == 2 and show["n_drones"] == 3
    assert [v["version"] for v in show["versions"]] == [1, 2]
    assert show["certificate"]["safe"] is True and show["filter_hints"] == []
    assert show["certificate"]["on_beat"] is True
    assert show["brief"] is None and [v["brief"] for v in show["versions"]] == [None, None]
    shown = preview_of(client, "turn")
    assert shown["format"] == "swarmgpt.preview/2" and shown["version"] == 2
    assert preview_of(client, "turn", version=1)["version"] == 1


def test_switching_versions(client, saved):
    chosen = client.post("/api/shows/turn/versions/1/select")
    assert chosen.status_code == 200 and chosen.json()["current_version"] == 1
    assert preview_of(client, "turn")["version"] == 1
    missing = client.post("/api/shows/turn/versions/7/select")
    assert missing.status_code == 400 and "no version 7" in detail(missing)


def test_song_streams_with_ranges_for_seeking(client, saved, library):
    whole = client.get("/api/shows/turn/song")
    assert whole.status_code == 200 and whole.headers["content-type"] == "audio/wav"
    assert whole.content == load_show(library / "turn").song.read_bytes()
    part = client.get("/api/shows/turn/song", headers={"Range": "bytes=100-199"})
    assert part.status_code == 206 and part.content == whole.content[100:200]


def test_download_the_show_folder_as_zip(client, saved, library):
    response = client.get("/api/shows/turn/download/show.zip")
    assert response.status_code == 200
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    manifest = json.loads(archive.read("turn/show.json"))
    version2 = next(e for e in manifest["versions"] if e["version"] == 2)
    assert f"turn/versions/{version2['dir']}/trajectories.npz" in archive.namelist()
    assert archive.read(f"turn/{manifest['song']}") == load_show(library / "turn").song.read_bytes()


def test_rename_and_delete(client, saved, library):
    assert client.patch("/api/shows/turn", json={"name": "spin 2"}).json() == {"name": "spin 2"}
    assert [s["name"] for s in client.get("/api/shows").json()] == ["spin 2"]
    assert client.get("/api/shows/spin 2/preview").status_code == 200
    assert client.delete("/api/shows/spin 2").json() == {"deleted": "spin 2"}
    assert client.get("/api/shows").json() == []
    assert not (library / "spin 2").exists()


def test_unknown_show_is_a_404_with_a_message(client):
    for method, path in (("get", "/api/shows/ghost"), ("get", "/api/shows/ghost/preview"),
                         ("delete", "/api/shows/ghost"), ("post", "/api/shows/ghost/versions/1/select")):
        response = getattr(client, method)(path)
        assert response.status_code == 404, path
        assert detail(response) == "show 'ghost': no such show in the library"


@pytest.mark.parametrize("name", ["../evil", "..", "a/b", "/etc", ".hidden", "x" * 65, "a\\b", ""])
def test_path_traversal_in_names_is_refused(client, saved, library, name):
    renamed = client.patch("/api/shows/turn", json={"name": name})
    assert renamed.status_code == 400 and "show name" in detail(renamed)
    created = client.post("/api/shows", json={"name": name, "song": "demo", "prompt": "x"})
    assert created.status_code == 400 and "show name" in detail(created)
    assert sorted(p.name for p in library.iterdir()) == [".songs", "turn"]


def test_traversal_through_the_url_never_reaches_the_file_system(client, saved):
    for path in ("/api/shows/..%2F..%2Fetc/preview", "/api/shows/%2E%2E/song",
                 "/vendor/three/..%2F..%2Fpackage.json", "/vendor/three/build/../../package.json"):
        response = client.get(path)
        assert response.status_code in (400, 404), path
        assert "detail" in response.json()


# --- uploads -----------------------------------------------------------------------------

def test_the_bundled_demo_song_is_offered(client):
    songs = client.get("/api/songs").json()
    assert [s["id"] for s in songs["bundled"]] == ["demo"]
    assert songs["bundled"][0]["bytes"] > 0 and songs["uploaded"] == []
    assert songs["max_upload_bytes"] == 400_000


def test_upload_a_song_and_find_it_listed(client, tmp_path, library):
    data = wav_bytes(tmp_path)
    response = client.post("/api/songs", files={"file": ("../../../my song.wav", data, "audio/wav")})
    assert response.status_code == 200
    song = response.json()
    assert song["name"] == "my song.wav" and song["bytes"] == len(data)
    assert song["id"].endswith(".wav") and "/" not in song["id"]
    assert (library / ".songs" / song["id"]).read_bytes() == data
    assert client.get("/api/songs").json()["uploaded"] == [song]
    assert not (tmp_path / "my song.wav").exists()


def test_oversized_upload_is_refused(client, tmp_path, library):
    data = wav_bytes(tmp_path, seconds=12.0)  # 529 kB > the 400 kB limit of this app
    response = client.post("/api/songs", files={"file": ("big.wav", data, "audio/wav")})
    assert response.status_code == 413
    assert "larger than the limit of 0.4 MB" in detail(response)
    assert list((library / ".songs").iterdir()) == []


def test_oversized_upload_without_a_length_is_cut_off_while_reading(library, tmp_path):
    from swarmgpt.web.library import Library, TooLargeError

    songs = Library(library, max_upload_bytes=10_000)
    with pytest.raises(TooLargeError, match="larger than the limit"):
        songs.save_upload(io.BytesIO(wav_bytes(tmp_path)), "clicks.wav")
    assert list((library / ".songs").iterdir()) == []


@pytest.mark.parametrize("filename, content, message", [
    ("notes.txt", b"hello", "not an audio file"),
    ("fake.wav", b"this is plain text, not a RIFF file" * 10, "its content is not WAV, FLAC, OGG or MP3"),
    ("renamed.mp3", b"RIFF\x00\x00\x00\x00WAVEfmt " + bytes(100), "named .mp3 but its content is WAV"),
])
def test_non_audio_upload_is_refused(client, library, filename, content, message):
    response = client.post("/api/songs", files={"file": (filename, content, "audio/wav")})
    assert response.status_code == 400 and message in detail(response)
    assert list((library / ".songs").iterdir()) == []


def test_upload_without_a_file_field(client):
    response = client.post("/api/songs", files={"other": ("a.wav", b"RIFF", "audio/wav")})
    assert response.status_code == 400 and "multipart field 'file'" in detail(response)


# --- creating shows: validation ------------------------------------------------------------

def test_bad_create_requests_get_readable_messages(client, saved):
    cases = [
        ({"name": "turn", "song": "demo", "prompt": "x"}, 409, "already exists"),
        ({"name": "n", "song": "0123456789abcdef.wav", "prompt": "x"}, 404, "no such uploaded song"),
        ({"name": "n", "song": "../../etc/passwd", "prompt": "x"}, 400, "not a song id"),
        ({"name": "n", "song": "demo", "prompt": "x", "llm": "/tmp/evil.gguf"}, 400,
         "use 'local' or an http(s):// URL"),
        ({"name": "n", "song": "demo", "prompt": "x", "config_toml": "[swarm\n"}, 400, "not valid TOML"),
        ({"name": "n", "song": "demo", "prompt": "   "}, 400, "say what you want"),
        ({"name": "n", "song": "demo", "prompt": "x", "drones": 0}, 422, "drones:"),
        ({"name": "n", "song": "demo", "prompt": "x", "modality": "dance"}, 422, "modality:"),
    ]
    for body, status, message in cases:
        response = client.post("/api/shows", json=body)
        assert response.status_code == status, (body, response.text)
        assert message in detail(response), (body, detail(response))
        assert isinstance(detail(response), str)


def test_refine_an_unknown_show(client):
    response = client.post("/api/shows/ghost/refine", json={"message": "higher"})
    assert response.status_code == 404 and "no such show" in detail(response)


def test_unknown_job(client):
    for path in ("/api/jobs/nope", "/api/jobs/nope/events"):
        response = client.get(path)
        assert response.status_code == 404 and detail(response) == "job 'nope': no such job"


def test_the_api_is_documented(client):
    spec = client.get("/openapi.json").json()
    for path in ("/api/songs", "/api/shows", "/api/shows/{name}/refine", "/api/jobs/{job_id}/events",
                 "/api/jobs/{job_id}/cancel", "/api/shows/{name}/preview"):
        assert path in spec["paths"], path
    create = spec["components"]["schemas"]["CreateShow"]["properties"]
    assert {"name", "song", "prompt", "drones", "config_toml", "llm", "modality"} <= set(create)


def test_the_page_and_three_js_are_served_locally(client):
    page = client.get("/")
    assert page.status_code == 200 and "importmap" in page.text
    assert "cdn" not in page.text.lower() and "https://" not in page.text
    for name in ("build/three.module.js", "build/three.core.js",
                 "examples/jsm/controls/OrbitControls.js"):
        response = client.get(f"/vendor/three/{name}")
        assert response.status_code == 200 and response.headers["content-type"].startswith("text/javascript")
    assert client.get("/static/app.js").status_code == 200


# --- creating shows: the real pipeline ------------------------------------------------------

def upload(client, tmp_path, seconds):
    data = click_song(tmp_path / "clicks.wav", duration=seconds).read_bytes()
    return client.post("/api/songs", files={"file": ("clicks.wav", data, "audio/wav")}).json()["id"]


def test_create_from_a_choreography_streams_every_stage(client, tmp_path, library):
    song = upload(client, tmp_path, seconds=6.0)
    started = client.post("/api/shows", json={"name": "clicks", "song": song, "drones": 3,
                                              "choreography": ROTATE})
    assert started.status_code == 202, started.text
    events = events_of(client, started.json()["id"])
    assert events[-1]["type"] == "done", events[-1]
    stages = [e["stage"] for e in events if e["type"] == "progress"]
    assert [s for i, s in enumerate(stages) if s not in stages[:i]] == [
        "analyse", "render", "filter", "certify", "save", "preview"]
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    result = events[-1]["result"]
    assert result["show"] == "clicks" and result["version"] == 1
    shown = preview_of(client, "clicks")
    assert shown["n_drones"] == 3 and shown["certificate"]["safe"] == result["safe"]
    stages = [e["stage"] for e in events if e["type"] == "progress"]
    assert stages[-1] == "preview"  # built by the job, so the page opens it at once
    assert client.get(f"/api/jobs/{started.json()['id']}").json()["state"] == "done"


def test_a_job_can_be_cancelled(client, tmp_path, library):
    song = upload(client, tmp_path, seconds=8.0)
    job = client.post("/api/shows", json={"name": "stopped", "song": song, "drones": 3,
                                          "choreography": ROTATE}).json()
    assert client.post(f"/api/jobs/{job['id']}/cancel").status_code == 200
    events = events_of(client, job["id"])
    assert events[-1]["type"] == "cancelled"
    assert not (library / "stopped").exists()
    # the name is free again, and the server still serves
    again = client.post("/api/shows", json={"name": "stopped", "song": song, "drones": 3,
                                            "choreography": ROTATE})
    assert again.status_code == 202
    client.post(f"/api/jobs/{again.json()['id']}/cancel")
    events_of(client, again.json()["id"])


def test_a_choreography_that_does_not_validate_fails_the_job_readably(client, tmp_path):
    song = upload(client, tmp_path, seconds=4.0)
    broken = {"modality": "primitives", "actions": [{"primitive": "moonwalk", "drones": "all",
                                                     "start_beat": 0, "end_beat": 2, "params": {}}]}
    job = client.post("/api/shows", json={"name": "broken", "song": song, "drones": 2,
                                          "choreography": broken}).json()
    events = events_of(client, job["id"])
    assert events[-1]["type"] == "failed"
    assert "moonwalk" in events[-1]["message"]
    assert "internal error" not in events[-1]["message"]
    assert client.get("/api/shows").json() == []


def test_a_dead_model_endpoint_fails_the_job_with_a_clear_message(client, tmp_path):
    song = upload(client, tmp_path, seconds=4.0)
    job = client.post("/api/shows", json={"name": "nomodel", "song": song, "drones": 2,
                                          "prompt": "a slow turn",
                                          "llm": "http://127.0.0.1:9/v1", "model": "none"}).json()
    deadline = time.monotonic() + 120
    events = events_of(client, job["id"])
    assert time.monotonic() < deadline
    assert events[-1]["type"] == "failed"
    assert "127.0.0.1:9" in events[-1]["message"]
    assert "internal error" not in events[-1]["message"]
    # the server keeps serving
    assert client.get("/api/shows").status_code == 200


def test_rename_onto_an_existing_show_is_a_conflict(client, saved, library):
    handmade_show(library / "other", n_drones=2)
    response = client.patch("/api/shows/turn", json={"name": "other"})
    assert response.status_code == 409 and "already exists" in detail(response)
    assert sorted(s["name"] for s in client.get("/api/shows").json()) == ["other", "turn"]


# --- exports -------------------------------------------------------------------------------

@pytest.fixture
def lift(library, client, tmp_path):
    """A show named 'lift' that flies from the ground and back (the flight exports take only
    those; the hand-made 'turn' starts in the air)."""
    save_ground_show(library / "shows" / "lift", click_song(tmp_path / "song.wav", 12.0))
    return "lift"


def test_export_then_download_each_file_and_the_zip(client, lift):
    assert client.get("/api/shows/lift/exports").json()["files"] == []
    assert client.get("/api/shows/lift/exports.zip").status_code == 404
    job = client.post("/api/shows/lift/export", json={"formats": ["setpoints", "skyc"]})
    assert job.status_code == 202
    events = events_of(client, job.json()["id"])
    assert events[-1]["type"] == "done", events[-1]
    assert {e["stage"] for e in events if e["type"] == "progress"} == {"export"}
    listed = client.get("/api/shows/lift/exports").json()
    assert listed["version"] == 1
    assert sorted(f["path"] for f in listed["files"]) == ["setpoints.csv", "show.skyc"]
    table = client.get("/api/shows/lift/exports/setpoints.csv")
    assert table.status_code == 200 and table.text.startswith("t,drone,x,y,z")
    archive = zipfile.ZipFile(io.BytesIO(client.get("/api/shows/lift/exports.zip").content))
    assert sorted(archive.namelist()) == ["lift-exports/export.json", "lift-exports/setpoints.csv",
                                          "lift-exports/show.skyc"]
    assert all(f["version"] == 1 and not f["stale"] for f in listed["files"])
    assert {f["format"] for f in listed["files"]} == {"setpoints", "skyc"}
    skyc = zipfile.ZipFile(io.BytesIO(client.get("/api/shows/lift/exports/show.skyc").content))
    assert "show.json" in skyc.namelist()


def test_a_crazyswarm_export_is_certified_as_fitted(client, lift):
    job = client.post("/api/shows/lift/export", json={"formats": ["crazyswarm"]})
    events = events_of(client, job.json()["id"])
    assert events[-1]["type"] == "done", events[-1]
    certificate = events[-1]["result"]["crazyflie_certificate"]
    assert certificate["sample_rate_hz"] >= 100 - 1e-6 and "safe" in certificate
    listed = [f["path"] for f in client.get("/api/shows/lift/exports").json()["files"]]
    assert "crazyswarm/certificate.json" in listed


def test_a_show_that_starts_in_the_air_gets_no_flight_files(client, saved):
    job = client.post("/api/shows/turn/export", json={"formats": ["skyc"]})
    events = events_of(client, job.json()["id"])
    assert events[-1]["type"] == "failed" and "starts in the air" in events[-1]["message"]
    assert client.get("/api/shows/turn/exports").json()["files"] == []


def test_export_requests_that_cannot_be_served(client, saved):
    for path in ("/api/shows/turn/exports/nothing.csv", "/api/shows/turn/exports/../show.json",
                 "/api/shows/turn/exports/%2E%2E/%2E%2E/show.json"):
        response = client.get(path)
        assert response.status_code == 404, path
    job = client.post("/api/shows/turn/export", json={"formats": ["hologram"]}).json()
    events = events_of(client, job["id"])
    assert events[-1]["type"] == "failed" and "unknown format(s) 'hologram'" in events[-1]["message"]


# --- the command -----------------------------------------------------------------------------

def test_serve_is_a_command_with_host_and_port():
    import typer
    from typer.testing import CliRunner

    from swarmgpt.cli import web_cmd

    app = typer.Typer()
    web_cmd.register(app)
    app.command("noop")(lambda: None)  # a second command, so `serve` is a subcommand
    result = CliRunner().invoke(app, ["serve", "--help"])
    assert result.exit_code == 0
    for option in ("--host", "--port", "--library", "--max-upload-mb"):
        assert option in result.output


# --- one library with the CLI ------------------------------------------------------------------

def test_a_show_made_by_the_cli_in_the_library_is_listed_and_a_web_show_is_a_cli_folder(
        client, tmp_path, library):
    from typer.testing import CliRunner

    from swarmgpt.cli import _register_commands, app

    # `swarmgpt create --out shows/NAME` writes a show folder directly in the library folder
    handmade_show(library / "from cli", n_drones=2)
    assert [s["name"] for s in client.get("/api/shows").json()] == ["from cli"]
    song = upload(client, tmp_path, seconds=6.0)
    job = client.post("/api/shows", json={"name": "from web", "song": song, "drones": 2,
                                          "choreography": ROTATE}).json()
    assert events_of(client, job["id"])[-1]["type"] == "done", events_of(client, job["id"])[-1]
    # ... and a show made in the browser is a folder the CLI checks by its path
    _register_commands()
    result = CliRunner().invoke(app, ["check", str(library / "from web"), "--json"])
    assert result.exit_code in (0, 1, 3), result.output
    assert json.loads(result.output)["safe"] == client.get("/api/shows/from web").json()["certificate"]["safe"]
    assert sorted(p.name for p in library.iterdir()) == [".songs", "from cli", "from web"]


def swarmgpt_cli(*args: str):
    """Run a `swarmgpt` command in this process; returns typer's result."""
    from typer.testing import CliRunner

    from swarmgpt.cli import _register_commands, app

    _register_commands()
    return CliRunner().invoke(app, [str(a) for a in args])


def test_exports_are_one_folder_for_the_cli_and_the_web_each_file_with_its_version(
        client, lift, library):
    from dataclasses import replace

    from swarmgpt.show import add_version

    folder = library / "shows" / "lift"
    result = swarmgpt_cli("export", folder, "--format", "setpoints")
    assert result.exit_code == 0, result.output
    listed = client.get("/api/shows/lift/exports").json()
    assert [(f["path"], f["format"], f["version"], f["stale"]) for f in listed["files"]] == [
        ("setpoints.csv", "setpoints", 1, False)]
    assert client.get("/api/shows/lift/exports/setpoints.csv").text.startswith("t,drone,x,y,z")

    # a new version: the CLI's export of version 1 is still listed, as version 1's
    show = load_show(folder)
    add_version(show, replace(show.current, number=2, note="again"))
    job = client.post("/api/shows/lift/export", json={"formats": ["skyc"]}).json()
    assert events_of(client, job["id"])[-1]["type"] == "done"
    listed = client.get("/api/shows/lift/exports").json()
    assert listed["version"] == 2
    assert {f["path"]: (f["version"], f["stale"]) for f in listed["files"]} == {
        "setpoints.csv": (1, True), "show.skyc": (2, False)}
    assert sorted(p.name for p in (folder / "exports").iterdir()) == [
        "export.json", "setpoints.csv", "show.skyc"]


def test_a_show_the_cli_creates_opens_in_the_web_app_without_building_its_preview(
        client, library, tmp_path, monkeypatch):
    choreography = tmp_path / "rotate.json"
    choreography.write_text(json.dumps(ROTATE))
    song = click_song(tmp_path / "clicks.wav", duration=6.0)
    result = swarmgpt_cli("create", song, "--drones", "2", "--choreography", choreography,
                          "--out", library / "cli")
    assert result.exit_code in (0, 3), result.output
    stored = list(library.glob("cli/versions/*/.preview-*.bin.gz"))
    assert len(stored) == 1
    written = stored[0].stat().st_mtime_ns

    def no_load(*_):
        raise AssertionError("the web app loaded the show (a big one takes seconds)")

    # everything the page asks for when it opens the show comes without loading it again
    monkeypatch.setattr(preview, "preview_arrays", no_load)
    monkeypatch.setattr(preview, "load_show", no_load)
    monkeypatch.setattr("swarmgpt.web.app.load_show", no_load)
    assert client.get("/api/shows").json()[0]["name"] == "cli"
    response = client.get("/api/shows/cli/preview")
    assert response.status_code == 200, response.text
    assert response.headers["etag"].strip('"') in stored[0].name
    assert preview.decode(response.content)["n_drones"] == 2
    assert stored[0].stat().st_mtime_ns == written
    summary = client.get("/api/shows/cli").json()
    assert summary["n_drones"] == 2 and summary["certificate"]["safe"] is True
    assert client.get("/api/shows/cli/song").content == song.read_bytes()
    assert client.get("/api/shows/cli/exports").json()["files"] == []


def test_a_library_in_the_earlier_layout_is_still_read(tmp_path):
    old = tmp_path / "old library"
    handmade_show(old / "shows" / "kept", n_drones=2)
    (old / "songs").mkdir()
    song_bytes = wav_bytes(tmp_path)
    (old / "songs" / "0123456789abcdef.wav").write_bytes(song_bytes)
    (old / "songs" / "0123456789abcdef.wav.json").write_text(json.dumps({"name": "old song.wav"}))
    with TestClient(create_app(old)) as client:
        assert [s["name"] for s in client.get("/api/shows").json()] == ["kept"]
        assert client.get("/api/shows/kept").json()["n_drones"] == 2
        assert preview_of(client, "kept")["n_drones"] == 2
        assert client.get("/api/songs").json()["uploaded"] == [
            {"id": "0123456789abcdef.wav", "name": "old song.wav", "bytes": len(song_bytes)}]
        assert client.patch("/api/shows/kept", json={"name": "moved"}).status_code == 200
        assert client.get("/api/shows/moved").status_code == 200
        # new shows go directly into the library; the old container is not a show name
        assert client.post("/api/shows", json={"name": "shows", "song": "demo",
                                               "prompt": "x"}).status_code == 409


def test_import_a_downloaded_show_folder(client, saved, library):
    archive = client.get("/api/shows/turn/download/show.zip").content
    imported = client.post("/api/shows/import", files={"file": ("turn.zip", archive, "application/zip")},
                           data={"name": "turn copy"})
    assert imported.status_code == 200, imported.text
    assert imported.json()["name"] == "turn copy" and imported.json()["current_version"] == 2
    assert sorted(s["name"] for s in client.get("/api/shows").json()) == ["turn", "turn copy"]
    np.testing.assert_array_equal(preview_of(client, "turn copy")["positions"],
                                  preview_of(client, "turn")["positions"])
    again = client.post("/api/shows/import", files={"file": ("turn.zip", archive, "application/zip")})
    assert again.status_code == 409 and "'turn': already exists" in detail(again)
    assert not any(p.name.startswith(".import-") for p in library.iterdir())


def zip_of(entries):
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return buffer.getvalue()


@pytest.mark.parametrize("entries, message", [
    (None, "not a ZIP archive"),
    ({"notes.txt": "hi"}, "holds 0 show.json files"),
    ({"a/show.json": "{}", "a/../../evil.txt": "x"}, "points outside the show folder"),
    ({"a/show.json": "{}"}, "not a complete show folder"),
])
def test_a_bad_import_says_what_is_wrong_with_the_file_and_leaves_nothing(client, library, entries,
                                                                           message):
    data = b"plain text" if entries is None else zip_of(entries)
    response = client.post("/api/shows/import", files={"file": ("my show.zip", data, "application/zip")})
    assert response.status_code == 400 and message in detail(response), detail(response)
    assert detail(response).startswith("import 'my show.zip': ")
    assert_no_server_paths(detail(response), library)
    assert sorted(p.name for p in library.iterdir()) == [".songs"]


# --- errors name what the person gave, never the server's files --------------------------------

def assert_no_server_paths(message, library):
    assert str(library) not in message and str(library.resolve()) not in message, message
    assert "/tmp" not in message and "Traceback" not in message and "site-packages" not in message, message


def test_no_failing_route_shows_a_server_path(client, saved, library, tmp_path, monkeypatch):
    handmade_show(library / "broken", n_drones=2)
    (library / "broken" / "show.json").write_text("{not json")
    failing = [
        ("get", "/api/shows/broken", {}), ("get", "/api/shows/broken/preview", {}),
        ("get", "/api/shows/broken/song", {}), ("get", "/api/shows/broken/exports", {}),
        ("post", "/api/shows/turn/versions/7/select", {}),
        ("get", "/api/shows/turn/preview?version=9", {}),
        ("get", "/api/shows/ghost", {}), ("delete", "/api/shows/ghost", {}),
        ("patch", "/api/shows/turn", {"json": {"name": "../x"}}),
        ("post", "/api/shows", {"json": {"name": "n", "song": "0123456789abcdef.wav", "prompt": "x"}}),
        ("post", "/api/shows", {"json": {"name": "n", "song": "demo", "prompt": "x",
                                         "config_toml": "[swarm]\nn_drones = -3\n"}}),
        ("post", "/api/songs", {"files": {"file": ("x.wav", b"RIFF", "audio/wav")}}),
        ("get", "/api/shows/turn/exports/nothing.csv", {}),
        ("get", "/vendor/three/../../package.json", {}),
    ]
    for method, path, kwargs in failing:
        response = getattr(client, method)(path, **kwargs)
        assert response.status_code >= 400, (path, response.text)
        assert_no_server_paths(detail(response), library)
    assert "broken" in detail(client.get("/api/shows/broken"))
    # the damaged folder is listed as such, and hides no other show
    assert client.get("/api/shows").json() == [
        {"name": "broken", "versions": 0, "current_version": None, "safe": None, "on_beat": None,
         "busy": False, "unreadable": True},
        {"name": "turn", "versions": 2, "current_version": 2, "safe": True, "on_beat": True,
         "busy": False}]

    # a bug: the server's log has the traceback, the person gets the route and the kind
    monkeypatch.setattr("swarmgpt.web.preview.stored_summary", lambda *a: 1 / 0)
    with TestClient(create_app(library), raise_server_exceptions=False) as fresh:
        response = fresh.get("/api/shows/turn")
    assert response.status_code == 500
    assert detail(response) == ("GET /api/shows/turn: internal error (ZeroDivisionError); this is "
                                "a bug in swarmgpt, the server's log has the details")


def test_a_failed_job_names_the_uploaded_song_and_the_choreography(client, tmp_path, library):
    song = client.post("/api/songs", files={"file": ("my song.wav", wav_bytes(tmp_path, 4.0),
                                                     "audio/wav")}).json()["id"]
    broken = {"modality": "primitives", "actions": [{"primitive": "fly_to_moon", "drones": "all",
                                                     "start_beat": 0, "end_beat": 2, "params": {}}]}
    job = client.post("/api/shows", json={"name": "broken", "song": song, "drones": 2,
                                          "choreography": broken}).json()
    events = events_of(client, job["id"])
    message = events[-1]["message"]
    assert message.startswith("choreography: 1 problem(s): action 0: unknown primitive 'fly_to_moon'")
    for event in events:
        assert_no_server_paths(event.get("message", ""), library)
    # a song that cannot be analysed is named as it was uploaded
    from swarmgpt.web.app import public_message
    stored = library / ".songs" / song
    assert public_message(f"{stored}: too short", library.resolve(), {str(stored): "my song.wav"}) \
        == "my song.wav: too short"
    assert public_message("http://127.0.0.1:9/v1: refused; see /opt/x/y.gguf", library) \
        == "http://127.0.0.1:9/v1: refused; see y.gguf"


# --- API docs offline --------------------------------------------------------------------------

def test_the_interactive_docs_load_everything_from_this_server(client):
    page = client.get("/docs")
    assert page.status_code == 200 and "swagger-ui-bundle.js" in page.text
    assert "https://" not in page.text and "cdn" not in page.text.lower()
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css", "favicon-32x32.png"):
        response = client.get(f"/vendor/swagger-ui/{asset}")
        assert response.status_code == 200 and len(response.content) > 100, asset
    assert client.get("/redoc").status_code == 404  # ReDoc would need a CDN


# --- the preview on the wire -------------------------------------------------------------------

def test_the_preview_is_compressed_cached_per_version_and_kept_out_of_downloads(client, saved, library):
    first = client.get("/api/shows/turn/preview", headers={"Accept-Encoding": "gzip"})
    assert first.headers["content-encoding"] == "gzip"
    assert first.headers["content-type"] == "application/vnd.swarmgpt.preview"
    assert int(first.headers["content-length"]) < len(first.content) / 2  # compressed on the wire
    tag = first.headers["etag"]
    again = client.get("/api/shows/turn/preview", headers={"If-None-Match": tag})
    assert again.status_code == 304 and again.content == b""
    plain = client.get("/api/shows/turn/preview", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and plain.content == first.content
    stored = list(library.glob("turn/versions/*/.preview-*.bin.gz"))
    assert len(stored) == 1 and tag.strip('"') in stored[0].name
    earlier = client.get("/api/shows/turn/preview?version=1")
    assert earlier.headers["etag"] != tag and earlier.headers["x-show-version"] == "1"
    names = zipfile.ZipFile(io.BytesIO(client.get("/api/shows/turn/download/show.zip").content)).namelist()
    assert not any(".preview" in n for n in names)
    # a new version of the same show is a new preview
    client.post("/api/shows/turn/versions/1/select")
    assert client.get("/api/shows/turn/preview").headers["etag"] == earlier.headers["etag"]


def test_a_show_made_elsewhere_gets_its_preview_built_ahead_once_listed(client, saved, library):
    stored = lambda: list(library.glob("turn/versions/*/.preview-*.bin.gz"))  # noqa: E731
    assert stored() == []
    client.get("/api/shows")
    deadline = time.monotonic() + 60
    while not stored():
        assert time.monotonic() < deadline, "the preview was not built in the background"
        time.sleep(0.05)
    tag = client.get("/api/shows/turn/preview").headers["etag"].strip('"')
    assert [p.name for p in stored()] == [f".preview-{tag}.bin.gz"]
