"""Benchmark: the web app with big shows, today's against a baseline revision, one process.

For each show size (drones × seconds) it writes the same show twice, with today's and with the
baseline's own constructors (six primitives rendered at 100 Hz for the flown trajectories, a
2 cm smooth deviation from the design, a real certificate, a click-track song), serves each
with its own revision's web app (server, page and viewer) and measures both:

- ``build_s``: the preview built the first time, from the saved folder (what the first open of
  a CLI-made show waited for when nothing had built it); ``wire_bytes`` (gzip);
  ``stored_read_s``: the same preview read back, as a fresh server does;
- in headless Chromium (software WebGL: SwiftShader, no GPU), against a live server:
  ``ready_to_play_s`` from the page asking for the preview to the show ready to play (fetched,
  decoded, uploaded to the GPU); ``fps``, frames drawn per second while the flight plays
  (``--fps-seconds``); ``render_ms``, one frame drawn and finished (a pixel read back) with
  the page paused, averaged over 40 frames. Each is the median of ``--repeats`` runs, today's
  and the baseline's alternating, each in a fresh browser context.

Prints one JSON object. The machine is shared (2 cores, other engineers' jobs, their load
average is in the output): read times as rough and compare the two sides of one row, bytes
as exact.

    .venv/bin/python bench/preview.py [--shows 10x30,200x69,1000x180] [--baseline 3d12026]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import os
import platform
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("SCIPY_ARRAY_API", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from baseline import load_baseline  # noqa: E402
from test_web_preview import click_song  # noqa: E402

BEAT = 0.5  # s (120 BPM)
RATE_HZ = 100.0  # flown samples per second, as the safety filter writes them (≥ 100 Hz)
#: One frame drawn and finished, ms, averaged over 40 frames of the flight (the page paused).
RENDER_COST = """async () => {
  const v = swarmgpt.viewer, gl = v.renderer.getContext(), pixel = new Uint8Array(4);
  const began = performance.now();
  for (let i = 0; i < 40; i++) {
    v.render(v.payload.t0 + 2 + i * 0.04);
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
  }
  return (performance.now() - began) / 40;
}"""


def act(primitive: str, start: int, end: int, **params) -> dict:
    return {"primitive": primitive, "drones": "all", "start_beat": start, "end_beat": end, "params": params}


def bench_actions(n_beats: int) -> list[dict]:
    """Waves and climbs over the song: valid for any swarm size in its grown arena."""
    part = (n_beats - 1) // 6
    return [act("wave", 0, part, mu1=2, mu2=1, amplitude_m=0.3, speed_m_s=0.5),
            act("move_z", part, 2 * part, dz_m=0.3),
            act("wave", 2 * part, 3 * part, mu1=3, mu2=2, amplitude_m=0.25, speed_m_s=0.6),
            act("wave", 3 * part, 4 * part, mu1=1, mu2=3, amplitude_m=0.2, speed_m_s=0.4),
            act("wave", 4 * part, 5 * part, mu1=1, mu2=1, amplitude_m=0.3, speed_m_s=0.3),
            act("move_z", 5 * part, 6 * part, dz_m=-0.3)]


def make_show(package: str, folder: Path, n_drones: int, seconds: float) -> dict:
    """Write the bench show with ``package``'s own constructors (``swarmgpt`` or a baseline's
    ``swarmgpt_<sha>``: the folder formats' names differ between revisions)."""
    pkg = {stage: importlib.import_module(f"{package}.{stage}") for stage in (
        "config", "motion", "music.types", "safety.types", "safety.certify", "show")}
    config = pkg["config"].load_config(None, drones=n_drones)
    beats = np.arange(0.5, seconds, BEAT)
    analysis = pkg["music.types"].analysis_from_beats(beats, duration=seconds)
    choreography = pkg["motion"].parse_choreography(
        {"actions": bench_actions(beats.size)}, analysis, config)
    reference = pkg["motion"].render(choreography, analysis, config, rate_hz=RATE_HZ)
    t = reference.t
    phase = np.linspace(0, 2 * np.pi, n_drones, endpoint=False)[:, None]
    wobble = 0.02 * np.sin(0.7 * t[None, :] + phase)  # the filter's small smooth corrections
    pos = reference.pos + np.stack([wobble, np.roll(wobble, 1, axis=0), 0.5 * wobble], axis=-1)
    vel = np.gradient(pos, t, axis=1)
    steps = int(t[-1] * config.filter.rate_hz) + 1
    step_t = np.arange(steps) / config.filter.rate_hz
    trajectories = pkg["safety.types"].Trajectories(
        rate_hz=RATE_HZ, t=t, pos=pos, vel=vel, acc=np.gradient(vel, t, axis=1),
        control_rate_hz=config.filter.rate_hz,
        ref_pos=np.stack([np.stack([np.interp(step_t, t, pos[n, :, a]) for a in range(3)], -1)
                          for n in range(n_drones)]),
        ref_vel=np.zeros((n_drones, steps, 3)), iterations=np.zeros((steps, n_drones), int),
        converged=np.ones((steps, n_drones), bool), residual=np.zeros((steps, n_drones)),
        fallback=np.zeros((steps, n_drones), int))
    report = pkg["safety.certify"].certify(trajectories, config, reference)
    version = pkg["show"].ShowVersion(number=1, choreography=choreography, reference=reference,
                                      trajectories=trajectories, report=report, note="bench",
                                      created=pkg["show"].now_iso())
    with tempfile.TemporaryDirectory() as scratch:
        song = click_song(Path(scratch) / "clicks.wav", duration=seconds)
        pkg["show"].save_new_show(folder, song, analysis, config, version)
    return {"safe": bool(report.safe), "samples": int(t.size)}


@contextlib.contextmanager
def live_server(app):
    """``app`` under uvicorn on a free local port, in a thread; yields its URL."""
    import uvicorn

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}/"
    finally:
        server.should_exit = True
        thread.join(timeout=30)


def play_once(browser, url: str, name: str, fps_seconds: float, script: str = "") -> dict:
    """Open the show in a fresh context, then measure ready time, render cost and frame rate."""
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    page = context.new_page()
    page.goto(url)
    page.wait_for_selector("body[data-ready=yes]")
    page.locator(f'#library li[data-show="{name}"] button', has_text="open").click()
    page.wait_for_function("swarmgpt.state.readyMs !== null", timeout=300_000)
    ready_ms = page.evaluate("swarmgpt.state.readyMs")
    if script:
        page.evaluate(script)
    page.evaluate("document.getElementById('audio').pause()")
    render_ms = page.evaluate(RENDER_COST)
    page.evaluate("swarmgpt.playFlight()")
    page.wait_for_timeout(700)
    start = page.evaluate("[swarmgpt.viewer.frames, performance.now()]")
    page.wait_for_timeout(fps_seconds * 1000)
    end = page.evaluate("[swarmgpt.viewer.frames, performance.now()]")
    context.close()
    return {"ready_to_play_s": ready_ms / 1000, "render_ms": render_ms,
            "fps": (end[0] - start[0]) / ((end[1] - start[1]) / 1000)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shows", default="10x30,200x69,1000x180", help="drones x seconds, comma-separated")
    parser.add_argument("--baseline", default="3d12026")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fps-seconds", type=float, default=4.0)
    parser.add_argument("--page-script", default="", help="JavaScript run in the page once the show "
                        "is open, before measuring (to take parts of the scene out and see their cost)")
    args = parser.parse_args()

    from playwright.sync_api import sync_playwright

    from test_web_browser import CHROMIUM, CHROMIUM_ARGS

    old = load_baseline(args.baseline)
    # The baseline's server finds three.js where today's does (its copy has no web/ beside it).
    importlib.import_module(f"{old.__name__}.web.vendor").NODE_MODULES = \
        importlib.import_module("swarmgpt.web.vendor").NODE_MODULES
    sides = {"today": "swarmgpt", "baseline": old.__name__}
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        libraries = {side: Path(scratch) / side for side in sides}
        specs = [(int(s.split("x")[0]), float(s.split("x")[1])) for s in args.shows.split(",")]
        row_of = {}
        for n_drones, seconds in specs:
            name = f"bench {n_drones}x{seconds:g}"
            row = {"drones": n_drones, "seconds": seconds}
            for side, package in sides.items():
                folder = libraries[side] / name
                row.update(make_show(package, folder, n_drones, seconds))
                stored = importlib.import_module(f"{package}.web.app").PreviewCache
                began = time.perf_counter()
                wire, _, _ = stored().get(folder)
                built = time.perf_counter() - began
                began = time.perf_counter()
                stored().get(folder)  # a fresh server: the stored preview is read
                row[side] = {"build_s": round(built, 2), "wire_bytes": len(wire),
                             "stored_read_s": round(time.perf_counter() - began, 3), "runs": []}
            row_of[name] = row
            results.append(row)
            print(json.dumps(row), file=sys.stderr)

        with contextlib.ExitStack() as stack:
            urls = {side: stack.enter_context(live_server(
                importlib.import_module(f"{package}.web.app").create_app(libraries[side])))
                for side, package in sides.items()}
            playwright = stack.enter_context(sync_playwright())
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                                 args=CHROMIUM_ARGS)
            for name, row in row_of.items():
                for repeat in range(args.repeats):
                    order = list(sides) if repeat % 2 == 0 else list(sides)[::-1]
                    for side in order:
                        run = play_once(browser, urls[side], name, args.fps_seconds, args.page_script)
                        run["load_average"] = os.getloadavg()[0]
                        row[side]["runs"].append({k: round(v, 3) for k, v in run.items()})
                for side in sides:
                    for key in ("ready_to_play_s", "render_ms", "fps"):
                        row[side][key] = round(statistics.median(r[key] for r in row[side]["runs"]), 3)
                row["fps_ratio"] = round(row["today"]["fps"] / row["baseline"]["fps"], 2)
                row["render_ratio"] = round(row["baseline"]["render_ms"] / row["today"]["render_ms"], 2)
                print(json.dumps(row), file=sys.stderr)
            browser.close()
    print(json.dumps({"bench": "web.preview", "baseline": args.baseline,
                      "machine": platform.processor() or platform.machine(),
                      "browser": "headless chromium, software WebGL (SwiftShader)",
                      "viewport": [1400, 900], "shared_machine": True, "cpus": os.cpu_count(),
                      "results": results}))


if __name__ == "__main__":
    main()
