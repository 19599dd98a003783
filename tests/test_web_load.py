"""The server under load, over real HTTP (uvicorn in a thread): many jobs at once, a client that
never reads its event stream, a cancelled job, a show deleted while a job works on it. The
server keeps serving everyone else and loses no show."""

from __future__ import annotations

import json
import shutil
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx

from live_server import LiveServer
from swarmgpt import pipeline
from test_web_api import ROTATE
from test_web_preview import click_song, handmade_show

FINISHED = ("done", "failed", "cancelled")


def upload_song(client, tmp_path, seconds=6.0):
    data = click_song(tmp_path / "clicks.wav", duration=seconds).read_bytes()
    return client.post("/api/songs", files={"file": ("clicks.wav", data, "audio/wav")}).json()["id"]


def wait_for(client, job_id, timeout=240.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["state"] in FINISHED:
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish")


def test_six_create_jobs_at_once_all_finish_while_the_server_answers(tmp_path):
    library = tmp_path / "library"
    with LiveServer(library, workers=2) as server, httpx.Client(base_url=server.url, timeout=60) as client:
        song = upload_song(client, tmp_path)
        names = [f"show {i}" for i in range(6)]

        def create(name):
            return client.post("/api/shows", json={"name": name, "song": song, "drones": 3,
                                                   "choreography": ROTATE})

        with ThreadPoolExecutor(6) as pool:
            started = list(pool.map(create, names))
        assert [r.status_code for r in started] == [202] * 6, [r.text for r in started]
        ids = [r.json()["id"] for r in started]

        # While they run: the song list answers, and bad requests get their codes.
        answers, stop = [], threading.Event()

        def poll_songs():
            with httpx.Client(base_url=server.url, timeout=60) as other:
                while not stop.is_set():
                    began = time.perf_counter()
                    status = other.get("/api/songs").status_code
                    answers.append((status, time.perf_counter() - began))
                    time.sleep(0.05)

        poller = threading.Thread(target=poll_songs)
        poller.start()
        try:
            assert create("show 0").status_code == 409
            assert client.post("/api/shows", json={"name": "../up", "song": song,
                                                   "prompt": "x"}).status_code == 400
            assert client.get("/api/jobs/0000").status_code == 404
            jobs = [wait_for(client, job_id) for job_id in ids]
            answered_while_running = len(answers)
        finally:
            stop.set()
            poller.join()
        assert [j["state"] for j in jobs] == ["done"] * 6, [j["error"] for j in jobs]
        assert sorted(s["name"] for s in client.get("/api/shows").json()) == names
        assert answered_while_running >= 3 and {status for status, _ in answers} == {200}
        slowest = max(seconds for _, seconds in answers)
        print(json.dumps({"song_list_answers": len(answers), "song_list_slowest_s": round(slowest, 3)}))


def test_a_client_that_never_reads_its_event_stream_holds_up_nobody(tmp_path):
    library = tmp_path / "library"
    handmade_show(library / "other", n_drones=2)
    with LiveServer(library) as server, httpx.Client(base_url=server.url, timeout=60) as client:
        release = threading.Event()

        def chatty(report):  # 6 MB of events: more than the socket buffers hold unread
            for step in range(20000):
                report("filter", step / 20000, "x" * 300)
            release.wait(30)
            return {"ok": True}

        job = server.app.state.jobs.submit("create", "chatty", chatty)
        slow = socket.create_connection(("127.0.0.1", server.port))
        slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)  # small, so it fills
        slow.sendall(f"GET /api/jobs/{job.id}/events HTTP/1.1\r\nHost: x\r\n\r\n".encode())
        try:
            time.sleep(0.5)
            for _ in range(5):  # everyone else is served meanwhile
                assert client.get("/api/shows").json()[0]["name"] == "other"
                assert client.get("/api/shows/other/preview").status_code == 200
            release.set()
            assert wait_for(client, job.id)["state"] == "done"
            # the slow client still gets every event, in order, when it finally reads
            slow.settimeout(30)
            received = bytearray()
            while b'"type": "done"' not in received[-4096:]:
                block = slow.recv(1 << 20)
                assert block, "stream ended before the done event"
                received += block
            seqs = [json.loads(line[len(b"data: "):])["seq"] for line in received.split(b"\n")
                    if line.startswith(b"data: ")]
            assert seqs == list(range(1, 20002))
        finally:
            slow.close()
        assert client.get("/api/songs").status_code == 200


def test_cancel_and_delete_while_jobs_run_lose_no_show(tmp_path):
    library = tmp_path / "library"
    handmade_show(library / "kept", n_drones=2)
    handmade_show(library / "busy", n_drones=2)
    handmade_show(library / "doomed", n_drones=2)
    with LiveServer(library) as server, httpx.Client(base_url=server.url, timeout=60) as client:
        song = upload_song(client, tmp_path, seconds=8.0)
        jobs = server.app.state.jobs
        # A job works on "busy": it cannot be deleted, renamed or refined under it.
        release = threading.Event()
        gated = jobs.submit("export", "busy", lambda report: release.wait(30) and {"ok": True})
        for method, path, body in (("DELETE", "/api/shows/busy", None),
                                   ("PATCH", "/api/shows/busy", {"name": "moved"}),
                                   ("POST", "/api/shows/busy/refine", {"message": "higher"})):
            response = client.request(method, path, json=body)
            assert response.status_code == 409, (path, response.text)
            assert f"busy with export job {gated.id}" in response.json()["detail"]

        # A create job cancelled mid-run leaves no folder; the others carry on.
        created = client.post("/api/shows", json={"name": "stopped", "song": song, "drones": 3,
                                                  "choreography": ROTATE}).json()
        deadline = time.monotonic() + 120
        while client.get(f"/api/jobs/{created['id']}").json()["last_event"] is None:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        client.post(f"/api/jobs/{created['id']}/cancel")
        assert wait_for(client, created["id"])["state"] == "cancelled"
        assert not (library / "stopped").exists()

        # A show removed from disk (say by `rm -r shows/doomed`) while its export waits: the job
        # fails with a message about the show, not the server's paths; nothing else is touched.
        go = threading.Event()

        def export_after_removal(report):
            go.wait(30)
            return pipeline.export_show(library / "doomed", ["setpoints"], report=report)

        doomed = jobs.submit("export", "doomed", export_after_removal)
        shutil.rmtree(library / "doomed")
        go.set()
        failed = wait_for(client, doomed.id)
        assert failed["state"] == "failed" and "doomed" in failed["error"]
        assert str(library) not in failed["error"] and "/tmp" not in failed["error"]

        release.set()
        assert wait_for(client, gated.id)["state"] == "done"
        assert sorted(s["name"] for s in client.get("/api/shows").json()) == ["busy", "kept"]
        assert client.delete("/api/shows/busy").status_code == 200
        assert [s["name"] for s in client.get("/api/shows").json()] == ["kept"]
