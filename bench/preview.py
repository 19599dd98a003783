"""Benchmark: the web preview of big shows, today's against a baseline revision, one process.

For each show size (drones × seconds) it writes a show folder (six primitives rendered at
100 Hz for the flown trajectories, a 2 cm smooth deviation from the design, a real certificate,
a click-track song) and measures:

- today: building the compressed preview the first time (what the create/refine job does, load
  included), its bytes on the wire (gzip), and, in headless Chromium against a live server, the
  time from the page asking for the preview to the show ready to play (fetched, decoded,
  uploaded to the GPU), then the frame rate while it plays the flight (``--fps-seconds``);
- the baseline (``--baseline``, default 770bcc4: main before the compact preview): its JSON
  preview built as its server did on a request, the bytes it sent (no compression). The
  baseline's all-pairs curve costs drones² × samples: it is skipped above
  ``--baseline-max-drones`` and said so.

Prints one JSON object. The machine is shared (2 cores, other engineers' jobs): read times as
rough, bytes as exact.

    .venv/bin/python bench/preview.py [--shows 200x69,1000x180] [--baseline 770bcc4]
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("SCIPY_ARRAY_API", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from baseline import load_baseline  # noqa: E402
from test_web_preview import click_song  # noqa: E402

from swarmgpt.web.app import PreviewCache  # noqa: E402

BEAT = 0.5  # s (120 BPM)
RATE_HZ = 100.0  # flown samples per second, as the safety filter writes them (≥ 100 Hz)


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
    ``swarmgpt_<sha>``: the folder formats differ between revisions)."""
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
    began = time.perf_counter()
    report = pkg["safety.certify"].certify(trajectories, config, reference)
    certify_s = time.perf_counter() - began
    version = pkg["show"].ShowVersion(number=1, choreography=choreography, reference=reference,
                                      trajectories=trajectories, report=report, note="bench",
                                      created=pkg["show"].now_iso())
    with tempfile.TemporaryDirectory() as scratch:
        song = click_song(Path(scratch) / "clicks.wav", duration=seconds)
        pkg["show"].save_new_show(folder, song, analysis, config, version)
    return {"certify_s": round(certify_s, 2), "safe": bool(report.safe), "samples": int(t.size)}


def browser_figures(library: Path, name: str, fps_seconds: float) -> dict:
    """Ready-to-play time and playback frame rate in headless Chromium, against a live server."""
    from playwright.sync_api import sync_playwright

    from live_server import LiveServer
    from test_web_browser import CHROMIUM, CHROMIUM_ARGS

    with LiveServer(library) as server, sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(server.url)
        page.wait_for_selector("body[data-ready=yes]")
        page.locator(f'#library li[data-show="{name}"] button', has_text="open").click()
        page.wait_for_function("swarmgpt.state.readyMs !== null", timeout=120_000)
        ready_ms = page.evaluate("swarmgpt.state.readyMs")
        page.evaluate("swarmgpt.playFlight()")
        page.wait_for_timeout(500)
        start = page.evaluate("[swarmgpt.viewer.frames, performance.now()]")
        page.wait_for_timeout(fps_seconds * 1000)
        end = page.evaluate("[swarmgpt.viewer.frames, performance.now()]")
        browser.close()
    return {"ready_to_play_s": round(ready_ms / 1000, 3),
            "fps": round((end[0] - start[0]) / ((end[1] - start[1]) / 1000), 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shows", default="200x69,1000x180", help="drones x seconds, comma-separated")
    parser.add_argument("--baseline", default="770bcc4")
    parser.add_argument("--baseline-max-drones", type=int, default=200)
    parser.add_argument("--fps-seconds", type=float, default=4.0)
    parser.add_argument("--no-browser", action="store_true")
    args = parser.parse_args()
    old = load_baseline(args.baseline)
    old_preview = importlib.import_module(f"{old.__name__}.web.preview")
    old_show = importlib.import_module(f"{old.__name__}.show")

    results = []
    with tempfile.TemporaryDirectory() as scratch:
        library = Path(scratch) / "library"
        for spec in args.shows.split(","):
            n_drones, seconds = int(spec.split("x")[0]), float(spec.split("x")[1])
            name = f"bench {n_drones}"
            folder = library / name
            made = make_show("swarmgpt", folder, n_drones, seconds)
            row = {"drones": n_drones, "seconds": seconds, **made}

            began = time.perf_counter()
            wire, _, _ = PreviewCache().get(folder)
            row["today"] = {"build_s": round(time.perf_counter() - began, 2), "wire_bytes": len(wire)}
            began = time.perf_counter()
            PreviewCache().get(folder)  # a fresh server: the stored preview is read
            row["today"]["stored_read_s"] = round(time.perf_counter() - began, 3)
            if not args.no_browser:
                row["today"].update(browser_figures(library, name, args.fps_seconds))

            if n_drones <= args.baseline_max_drones:
                old_folder = Path(scratch) / "baseline" / name
                make_show(old.__name__, old_folder, n_drones, seconds)
                began = time.perf_counter()
                payload = old_preview.preview_payload(old_show.load_show(old_folder))
                body = json.dumps(payload, allow_nan=False).encode()
                row["baseline"] = {"revision": args.baseline, "build_s": round(time.perf_counter() - began, 2),
                                   "wire_bytes": len(body), "compressed": False}
                row["wire_ratio"] = round(len(body) / len(wire), 1)
            else:
                row["baseline"] = {"revision": args.baseline, "skipped": "its all-pairs curve costs "
                                   f"{n_drones * (n_drones - 1) // 2} pairs x {made['samples']} samples"}
            results.append(row)
            print(json.dumps(row), file=sys.stderr)
    print(json.dumps({"bench": "web.preview", "machine": platform.processor() or platform.machine(),
                      "shared_machine": True, "results": results}))


if __name__ == "__main__":
    main()
