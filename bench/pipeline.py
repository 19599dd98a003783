"""Benchmark of the whole pipeline at scale: song + prompt -> a certified, ground-to-ground show.

For every song × swarm size × prompt it runs ``pipeline.create_from_prompt`` with the embedded
model (or the endpoint in ``OPENAI_BASE_URL``) and prints one JSON object: per run whether the
show is safe to fly, on the beat, certified; its violations per kind; the repairs the motion
stage made; how far the filter spread a crowded crossing (the largest offset, m); seconds per
stage; the take-off and landing figures; and a summary (share certified per size, mean seconds
per stage). With ``--baseline REV`` the same runs go through the package
as it was at git revision REV too (bench/baseline.py), in the same process, and the summary
compares the two.

Songs: the bundled demo song, ``demo_3min`` (the demo song played three times over, 3.4 minutes:
the issue's "3-minute, 200-drone show from prompt to certified"), and songs of contrasting
character rendered from MIDI through fluidsynth (tests/songs.py: ``dance_128`` lively,
``ballad_72`` slow). ``--baseline-sizes`` limits the baseline to some sizes (a baseline that
needs half an hour per 50-drone show would not fit a session).

    .venv/bin/python bench/pipeline.py --sizes 10 50 200 --prompts 3 --songs demo dance_128 ballad_72
    .venv/bin/python bench/pipeline.py --sizes 10 --prompts 1 --songs demo --baseline 770bcc4
    .venv/bin/python bench/pipeline.py --sizes 200 --prompts 1 --songs demo_3min
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from importlib import import_module
from pathlib import Path

import numpy as np

os.environ.setdefault("SCIPY_ARRAY_API", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the test songs

from swarmgpt import music  # noqa: E402

PROMPTS = (
    "A calm, floating opening; build up through the verse; an explosive chorus with spirals and "
    "fast turns; a gentle, slow ending.",
    "Design a drone show that fits this music.",
    "Start in a wide circle, then big waves and a grid in the middle, end in a star.",
)


def song_path(name: str) -> Path:
    if name == "demo":
        return music.demo_song_path()
    if name == "demo_3min":
        return _looped(music.demo_song_path(), times=3)
    import songs  # tests/songs.py: MIDI written by the project, rendered through fluidsynth

    return songs.render(songs.SONGS[name]())


def _looped(song: Path, times: int) -> Path:
    """``song`` played ``times`` times in a row, as a WAV file in the temp folder."""
    import soundfile

    out = Path(tempfile.gettempdir()) / f"{song.stem}-x{times}.wav"
    if not out.exists():
        audio, rate = soundfile.read(song, always_2d=True)
        soundfile.write(out, np.concatenate([audio] * times), rate)
    return out


def _first_flight_only(pipeline) -> None:
    """Switch off the pipeline's repair loop: no motion repair, no findings back to the model."""
    fly = pipeline.build_version
    pipeline.build_version = lambda *args, **kwargs: fly(*args, **{**kwargs, "max_repairs": 0})
    pipeline.safety_request = lambda *args, **kwargs: None


def _spread_max(trajectories) -> float | None:
    offsets = getattr(trajectories, "spread_m", None)
    return None if offsets is None else round(float(np.max(offsets)), 3)


def run(package, song: Path, drones: int, prompt: str, seed: int) -> dict:
    """One create; ``package`` is today's swarmgpt or a baseline revision of it."""
    config = import_module(f"{package.__name__}.config").load_config(drones=drones)
    pipeline = import_module(f"{package.__name__}.pipeline")
    timings: dict[str, float] = {}
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        try:
            show = pipeline.create_from_prompt(song, config, prompt, Path(folder) / "show",
                                                       seed=seed, timings=timings)
        except Exception as exc:  # a design that failed is a result too
            return {"error": f"{type(exc).__name__}: {exc}"[:300], "wall_s": round(time.perf_counter() - started, 1)}
        report = show.current.report
        counts: dict[str, int] = {}
        for v in report.violations:
            counts[v.kind] = counts.get(v.kind, 0) + 1
        return {
            "safe": bool(report.safe), "on_beat": bool(getattr(report, "on_beat", report.safe)),
            "certified": bool(getattr(report, "certified", report.safe)),
            "violations": getattr(report, "counts", counts),
            "repairs": list(getattr(show.current, "repairs", ())),
            "min_scaled_distance": round(report.min_scaled_distance, 3),
            "max_speed_mps": round(report.max_speed_mps, 3),
            "max_waypoint_error_m": round(report.max_waypoint_error_m, 3),
            # How far the filter spread a crowded crossing (None: a revision without safety.spread).
            "spread_max_m": _spread_max(show.current.trajectories),
            "phases": getattr(report, "phases", {}),
            "seconds": {k: round(v, 1) for k, v in timings.items()},
            "wall_s": round(time.perf_counter() - started, 1),
        }


def summary(runs: list[dict]) -> dict:
    out: dict = {}
    for size in sorted({r["drones"] for r in runs}):
        mine = [r for r in runs if r["drones"] == size]
        done = [r for r in mine if "error" not in r]
        stages: dict[str, float] = {}
        for r in done:
            for k, v in r["seconds"].items():
                stages[k] = stages.get(k, 0.0) + v / len(done)
        out[str(size)] = {"runs": len(mine), "certified": sum(r.get("certified", False) for r in mine),
                          "safe": sum(r.get("safe", False) for r in mine),
                          "failed_designs": len(mine) - len(done),
                          "repaired": sum(bool(r.get("repairs")) for r in done),
                          "mean_seconds": {k: round(v, 1) for k, v in stages.items()}}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--songs", nargs="+", default=["demo", "dance_128", "ballad_72"],
                        help="'demo', 'demo_3min' or a test song's name (tests/songs.py)")
    parser.add_argument("--sizes", nargs="+", type=int, default=[10, 50, 200], help="swarm sizes (drones)")
    parser.add_argument("--prompts", type=int, default=len(PROMPTS), help="how many of the prompts")
    parser.add_argument("--seed", type=int, default=0, help="the model's sampling seed")
    parser.add_argument("--baseline", default=None, help="git revision to run side by side")
    parser.add_argument("--baseline-sizes", nargs="+", type=int, default=None,
                        help="swarm sizes the baseline runs at too (default: all of --sizes)")
    parser.add_argument("--first-flight", action="store_true",
                        help="no motion repair and no model redesign: is the first design certified?")
    args = parser.parse_args()

    import swarmgpt

    packages = {"today": swarmgpt}
    if args.baseline:
        from baseline import load_baseline

        packages[args.baseline] = load_baseline(args.baseline)
    if args.first_flight:
        for package in packages.values():
            _first_flight_only(import_module(f"{package.__name__}.pipeline"))
    results = {name: [] for name in packages}
    for song in args.songs:
        path = song_path(song)
        for drones in args.sizes:
            for prompt in PROMPTS[:args.prompts]:
                for name, package in packages.items():
                    if name != "today" and args.baseline_sizes and drones not in args.baseline_sizes:
                        continue
                    result = {"song": song, "drones": drones, "prompt": prompt[:40],
                              **run(package, path, drones, prompt, args.seed)}
                    results[name].append(result)
                    print(json.dumps({name: result}), file=sys.stderr, flush=True)
    print(json.dumps({"machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
                      "summary": {name: summary(r) for name, r in results.items()},
                      "runs": results}, indent=1))


if __name__ == "__main__":
    main()
