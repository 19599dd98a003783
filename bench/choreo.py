"""Benchmark: does the choreographer follow the music and the person's words, measurably?
Today's code and a baseline revision side by side in one process, on real audio, with the
embedded model (SmolLM2-135M) unless ``OPENAI_BASE_URL`` names another.

Songs: the demo song and songs rendered here through fluidsynth from tests/songs.py
(``dance_128`` lively, ``ballad_72`` slow, ``sections_126`` with a loud chorus,
``crescendo_120`` swelling 24 dB inside one long section, ``bridge_112`` with a bridge 5 dB
under the band on either side). Every figure is measured on the rendered reference with
:mod:`swarmgpt.choreo.measures` (the same measures for both revisions):

* ``music``: neutral prompt per song: mean speed, Spearman rank correlation of speed against
  loudness over the song's sixths (and over its parts: sections, long ones cut at 32 beats),
  design time; ``lively_vs_slow`` speed ratio; with ``--music-seeds`` the correlations of
  designs with other seeds too.
* ``calm_explosive``: "calm opening, explosive chorus" on the demo song: chorus / opening speed.
* ``demo``: the demo prompt: primitives and speeds in the chorus.
* ``named``: held-out paraphrases naming a motion and a part, as first designs: share with the
  motion in the named part.
* ``refine``: held-out paraphrases per intent family, each a refinement of one neutral design:
  share that moved the asked measure as far as asked (speed >= +15 %, height >= +0.2 m,
  circling <= 0.7x, spread >= +20 %, amplitude >= +20 %, variety +1 primitive, and opposites)
  with the parts the words do not name unchanged, over the parts the brief reports on; the same
  over the song's sections beside it (``success_on_sections``); refinement time.
* ``scale``: design time at 10 and 200 drones on the demo song.
* ``render``: validating and rendering one fixed show on the demo song at 10 and 200 drones,
  the revisions interleaved (best of 3 each): what the pace that follows the loudness costs.

    nice -n 10 .venv/bin/python bench/choreo.py [--baseline 3d12026] [--per-family 3] [--named 6]
        [--families faster,higher] [--parts music,refine,render]

Design rows also say where the time goes: ``model_seconds`` (the model's answers), ``answers``
(how many it gave: one per part unless corrected) and the rest (options, validation, rendering).

The machine is shared: timings are side by side, never absolute.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "bench"), str(ROOT / "tests")]

from baseline import load_baseline  # noqa: E402

import swarmgpt  # noqa: E402
from swarmgpt import choreo, music  # noqa: E402
from swarmgpt.choreo import check  # noqa: E402
from swarmgpt.choreo.brief import make_brief, read_request  # noqa: E402
from swarmgpt.choreo.measures import measure_reference, primitives_in, rank_correlation, same_motion, sixth_edges, sixths  # noqa: E402
from swarmgpt.choreo.parts import parts_of_actions, plan_parts  # noqa: E402
from swarmgpt.music.energy import mean_dbfs, span_dbfs  # noqa: E402

NEUTRAL = "Design a drone show that fits this music."
CALM_EXPLOSIVE = "A calm opening, then an explosive chorus."
FAMILIES = {"faster": ("speed", 1), "slower": ("speed", -1), "higher": ("height", 1), "lower": ("height", -1),
            "wider": ("spread", 1), "tighter": ("spread", -1), "less_circling": ("circling", -1),
            "more_circling": ("circling", 1), "more_variety": ("variety", 1), "less_variety": ("variety", -1),
            "bigger": ("amplitude", 1), "smaller": ("amplitude", -1)}


class Revision:
    """One revision of the package: its analysis, config, design, refine and render."""

    def __init__(self, package, name: str):
        self.name, self.pkg = name, package
        self.backend = self._backend()

    def _backend(self):
        if os.environ.get("OPENAI_BASE_URL"):
            return self.pkg.choreo.OpenAIBackend(structured=os.environ.get("SWARMGPT_STRUCTURED", "json_object"))
        return self.pkg.choreo.LocalBackend()

    def analyse(self, path: Path):
        return self.pkg.music.analyze(path)

    def config(self, n: int):
        return self.pkg.config.load_config(drones=n)

    def design(self, analysis, config, prompt: str, seed: int = 0):
        started = time.perf_counter()
        result = self.pkg.choreo.design(analysis, config, prompt, self.backend, seed=seed)
        return result, time.perf_counter() - started

    def refine(self, session, message: str):
        started = time.perf_counter()
        result = self.pkg.choreo.refine(session, message, self.backend)
        return result, time.perf_counter() - started

    def render(self, choreography, analysis, config):
        return self.pkg.motion.render(choreography, analysis, config)


def songs() -> dict[str, Path]:
    from songs import get_song

    out = {"demo": music.demo_song_path()}
    for name in ("dance_128", "ballad_72", "sections_126", "crescendo_120", "bridge_112"):
        out[name] = get_song(name).path
    return out


def spans_of(analysis) -> list[tuple[int, int]]:
    return [(p.start_beat, p.end_beat) for p in plan_parts(analysis)]


def sixth_loudness(analysis, start: float, end: float) -> list[float]:
    """Loudness of the beats in each of the six windows of :func:`sixths` over [start, end] s."""
    edges = sixth_edges(start, end)
    out = []
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        inside = (analysis.beat_times >= a) & ((analysis.beat_times < b) | (k == 5) & (analysis.beat_times <= b))
        out.append(mean_dbfs(analysis.beat_dbfs[inside]) if inside.any() else -80.0)
    return out


def sixth_correlation(reference, analysis, start: float, end: float) -> tuple[list[float], list[float], float]:
    """Mean speed and loudness of the six windows of [start, end] s, and their rank correlation."""
    speeds = [m.mean_speed for m in sixths(reference, start, end)]
    loud = sixth_loudness(analysis, start, end)
    return speeds, loud, rank_correlation(speeds, loud)


def timing(result, seconds: float) -> dict:
    """Where a design's time went: the model's answers and everything else, s."""
    model = float(sum(a.seconds for a in result.attempts))
    return {"design_seconds": round(seconds, 1), "model_seconds": round(model, 1),
            "other_seconds": round(seconds - model, 1), "answers": len(result.attempts)}


def seed_correlations(rev: Revision, analysis, config, seeds: list[int]) -> list[dict]:
    """The two sixths correlations (whole song, beats' span) of a neutral design per seed."""
    out = []
    for seed in seeds:
        result, _ = rev.design(analysis, config, NEUTRAL, seed=seed)
        reference = rev.render(result.choreography, analysis, config)
        *_, whole = sixth_correlation(reference, analysis, 0.0, analysis.duration)
        *_, beats = sixth_correlation(reference, analysis, float(analysis.beat_times[0]), float(analysis.beat_times[-1]))
        out.append({"seed": seed, "whole_song": round(whole, 3), "beats_span": round(beats, 3)})
    return out


def music_row(rev: Revision, name: str, path: Path, n: int = 10, seeds: list[int] = ()) -> dict:
    analysis, config = rev.analyse(path), rev.config(n)
    result, seconds = rev.design(analysis, config, NEUTRAL)
    reference = rev.render(result.choreography, analysis, config)
    # The sixths of the beats' span: a choreography cannot move before the first beat or after
    # the last, and the loudness of a sixth is that of its beats. The song's own sixths (with
    # the still intro and tail) are kept for comparison with earlier runs.
    speeds, loud, correlation = sixth_correlation(reference, analysis, float(analysis.beat_times[0]),
                                                  float(analysis.beat_times[-1]))
    *_, whole_song = sixth_correlation(reference, analysis, 0.0, analysis.duration)
    spans = spans_of(analysis)
    part_speeds = [m.mean_speed for m in measure_reference(reference, analysis.beat_times, spans)]
    part_loud = span_dbfs(analysis, spans)
    return {"song": name, "tempo_bpm": round(analysis.tempo_bpm, 1), **timing(result, seconds),
            "mean_speed": round(float(np.linalg.norm(reference.vel, axis=-1)[:, reference.t >= 0].mean()), 3),
            "sixth_speeds": [round(v, 3) for v in speeds], "sixth_dbfs": [round(v, 1) for v in loud],
            "loudness_range_db": round(float(np.ptp(loud)), 1),
            "speed_loudness_rank_correlation": round(correlation, 3),
            "speed_loudness_rank_correlation_whole_song": round(whole_song, 3),
            "part_speed_loudness_rank_correlation": round(rank_correlation(part_speeds, part_loud), 3),
            "primitives": [a.primitive for a in result.choreography.actions],
            **({"other_seeds": seed_correlations(rev, analysis, config, list(seeds))} if seeds else {})}


def scoped_speeds(rev: Revision, path: Path, prompt: str) -> dict:
    """Mean speed of each scope the prompt names, with the parts' primitives."""
    analysis, config = rev.analyse(path), rev.config(10)
    result, seconds = rev.design(analysis, config, prompt)
    reference = rev.render(result.choreography, analysis, config)
    spans = spans_of(analysis)
    labels = [p.label for p in plan_parts(analysis)]
    brief = make_brief(prompt, analysis, spans, labels, config.limits.v_max, refining=False)
    measures = measure_reference(reference, analysis.beat_times, spans)
    report = getattr(result, "brief", None) or {}
    out = {**timing(result, seconds), "scopes": {},
           "targets": [{k: t.get(k) for k in ("ok", "name", "scope", "asked", "got")} for t in report.get("targets", [])]}
    for intent in brief.reading.intents:
        parts = choreo.brief.resolve_scope(intent.scope, analysis, spans, labels,
                                           span_dbfs(analysis, spans))
        w = np.array([analysis.beat_times[spans[k][1]] - analysis.beat_times[spans[k][0]] for k in parts])
        out["scopes"][intent.scope.kind] = {
            "beats": [list(spans[k]) for k in parts],
            "mean_speed": round(float(np.dot([measures[k].mean_speed for k in parts], w) / w.sum()), 3),
            "peak_speed": round(max(measures[k].peak_speed for k in parts), 3),
            "primitives": sorted({p for k in parts for p in primitives_in(result.choreography, *spans[k])})}
    return out


def named_row(rev: Revision, path: Path, item: list) -> dict:
    text, primitive, scope = item
    analysis, config = rev.analyse(path), rev.config(10)
    result, seconds = rev.design(analysis, config, text)
    spans = spans_of(analysis)
    labels = [p.label for p in plan_parts(analysis)]
    loud = span_dbfs(analysis, spans)
    intent = next((i for i in read_request(text).intents if i.kind == "want"), None)
    parts = choreo.brief.resolve_scope(intent.scope, analysis, spans, labels, loud) if intent else ()
    group = {"spiral": {"spiral", "spiral_speed"}}.get(primitive, {primitive})
    # Today's designer may cut a part into pieces: look at every action inside the scope.
    used = {p for k in parts for p in primitives_in(result.choreography, *spans[k])}
    return {"request": text, "primitive": primitive, "scope": scope, "design_seconds": round(seconds, 1),
            "parts": [list(spans[k]) for k in parts], "used": sorted(used), "ok": bool(group & used)}


def change_judged(analysis, windows: tuple, before_ref, after_ref, base, result, text: str,
                  measure: str, direction: int) -> dict:
    """Whether a refinement moved the asked measure as far as asked over the parts its words
    name, and left the other parts' motion as it was, measured on ``windows`` (parts)."""
    spans, labels = [(p.start_beat, p.end_beat) for p in windows], [p.label for p in windows]
    loud = span_dbfs(analysis, spans)
    weights = np.array([analysis.beat_times[b] - analysis.beat_times[a] for a, b in spans])
    intents = [i for i in read_request(text).intents if i.kind == "change" and i.measure == measure]
    scope = intents[0].scope if intents else choreo.brief.ScopeSpec()
    parts = list(choreo.brief.resolve_scope(scope, analysis, spans, labels, loud))
    if measure == "variety":
        b = len({p for k in parts for p in primitives_in(base.choreography, *spans[k])})
        a = len({p for k in parts for p in primitives_in(result.choreography, *spans[k])})
        moved = a >= b + 1 if direction > 0 else a <= max(b - 1, 1)
    else:
        name = choreo.brief.MEASURE_OF[measure]
        before = measure_reference(before_ref, analysis.beat_times, spans)
        after = measure_reference(after_ref, analysis.beat_times, spans)
        w = weights[parts]
        b = float(np.dot([before[k][name] for k in parts], w) / w.sum())
        a = float(np.dot([after[k][name] for k in parts], w) / w.sum())
        moved = check.change_met(measure, direction, b, a)
    others = [k for k in range(len(spans)) if k not in parts]
    kept = all(same_motion(before_ref, after_ref, analysis.beat_times, spans[k]) for k in others)
    return {"before": round(b, 3), "after": round(a, 3), "moved": bool(moved), "others_unchanged": bool(kept)}


def refinement_rows(rev: Revision, path: Path, phrases: dict[str, list[str]]) -> list[dict]:
    """Each phrase refines one neutral design. A refinement counts (``ok``) when it moved the
    asked measure over the parts the brief reports on (the design's parts, one per action: the
    measure the person is told, asked -> got); the same judged over the song's sections (long
    ones cut at 32 beats, where two moves make one window) is kept beside it (``on_sections``)."""
    analysis, config = rev.analyse(path), rev.config(10)
    base, _ = rev.design(analysis, config, NEUTRAL)
    before_ref = rev.render(base.choreography, analysis, config)
    # The parts the designer refines (one per action of the design) are the windows of its
    # asked -> got; amplitude (the largest distance from where a window starts) depends on
    # its window, so the song's sections are reported beside them.
    windows = {"parts": parts_of_actions(analysis, base.choreography.actions) or plan_parts(analysis),
               "sections": plan_parts(analysis)}
    rows = []
    for family, texts in phrases.items():
        measure, direction = FAMILIES[family]
        for text in texts:
            base.session.revert(0)
            try:
                result, seconds = rev.refine(base.session, text)
            except Exception as exc:  # a failed refinement counts as a miss, with its reason
                rows.append({"family": family, "request": text, "ok": False, "failure": str(exc)[:200]})
                continue
            after_ref = rev.render(result.choreography, analysis, config)
            judged = {name: change_judged(analysis, parts, before_ref, after_ref, base, result, text,
                                          measure, direction) for name, parts in windows.items()}
            on_parts, on_sections = judged["parts"], judged["sections"]
            ok = on_parts["moved"] and on_parts["others_unchanged"]
            print(f"{rev.name} {family}: {text!r} {on_parts['before']:.3f} -> {on_parts['after']:.3f} "
                  f"moved={on_parts['moved']} kept={on_parts['others_unchanged']} (sections: "
                  f"{on_sections['before']:.3f} -> {on_sections['after']:.3f} moved={on_sections['moved']}) "
                  f"{seconds:.1f} s", file=sys.stderr, flush=True)  # progress of a long run
            rows.append({"family": family, "request": text, **on_parts, "ok": bool(ok),
                         "on_sections": {**on_sections, "ok": bool(on_sections["moved"] and on_sections["others_unchanged"])},
                         "seconds": round(seconds, 1), "model_seconds": round(sum(x.seconds for x in result.attempts), 1),
                         "answers": len(result.attempts), "new_version": getattr(result, "changed", True)})
    return rows


#: The ``render`` row's show: one primitive per 16 beats of the demo song, all drones, small
#: enough to fly at 200 drones (after bench/motion.py's show).
RENDER_SHOW = [("form_layers", 0, 16, {"layers": 2, "layer_height_m": 0.9, "height_m": 0.6}),
               ("rotate", 16, 32, {"angle_deg": 45}),
               ("wave", 32, 48, {"mu1": 2, "mu2": 1, "amplitude_m": 0.4, "speed_m_s": 0.6}),
               ("form_cone", 48, 64, {"layer_height_m": 0.2, "height_m": 0.4}),
               ("twister", 64, 80, {"spin_deg_s": 5, "layer_spacing_m": 0.05}),
               ("spiral", 80, 96, {"turns": 0.1, "radius_factor": 1.02}),
               ("zig_zag", 96, 112, {"steps": 4, "offset_m": 0.2, "height_offset_m": 0.2}),
               ("form_grid", 112, 126, {"height_m": 1.2})]


def render_rows(revisions: list[Revision], path: Path, sizes: list[int], repeats: int = 3) -> dict:
    """Seconds to validate and to render :data:`RENDER_SHOW` per revision and swarm size, the
    revisions taking turns in every repeat (best of ``repeats``)."""
    data = {"actions": [{"primitive": p, "drones": "all", "start_beat": a, "end_beat": b, "params": params}
                        for p, a, b, params in RENDER_SHOW]}
    out: dict = {}
    for n in sizes:
        setups = {rev.name: (rev, rev.analyse(path), rev.config(n)) for rev in revisions}
        best = {name: {"validate_seconds": float("inf"), "render_seconds": float("inf")} for name in setups}
        for _ in range(repeats):
            for name, (rev, analysis, config) in setups.items():
                started = time.perf_counter()
                choreography = rev.pkg.motion.parse_choreography(data, analysis, config)
                validated = time.perf_counter()
                rev.render(choreography, analysis, config)
                done = time.perf_counter()
                best[name]["validate_seconds"] = min(best[name]["validate_seconds"], validated - started)
                best[name]["render_seconds"] = min(best[name]["render_seconds"], done - validated)
        out[str(n)] = {name: {k: round(v, 3) for k, v in row.items()} for name, row in best.items()}
    return out


def held_out(family: str, count: int) -> list:
    data = json.loads((ROOT / "tests" / "data" / "paraphrases.json").read_text())
    every = data["held_out_every"]
    phrases = [p for k, p in enumerate(data["families"][family]["phrases"]) if k % every == every - 1]
    return phrases[:count]


def family_summary(rows: list[dict]) -> dict:
    out = {}
    for family in FAMILIES:
        mine = [r for r in rows if r["family"] == family]
        if mine:
            out[family] = {"refinements": len(mine), "success": round(float(np.mean([r["ok"] for r in mine])), 3)}
    done = [r for r in rows if "seconds" in r]
    judged = [r for r in rows if "on_sections" in r]
    out["all"] = {"refinements": len(rows), "success": round(float(np.mean([r["ok"] for r in rows])), 3) if rows else None,
                  "success_on_sections": round(float(np.mean([r["on_sections"]["ok"] for r in judged])), 3) if judged else None,
                  "mean_seconds": round(float(np.mean([r["seconds"] for r in done])), 1) if done else None}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", default="3d12026", help="git revision to run side by side ('' for none)")
    parser.add_argument("--per-family", type=int, default=3, help="held-out phrases per refinement family")
    parser.add_argument("--families", type=lambda t: [f for f in t.split(",") if f], default=list(FAMILIES),
                        help=f"refinement families to run, comma-separated (default all: {','.join(FAMILIES)})")
    parser.add_argument("--named", type=int, default=6, help="held-out named-motion phrases")
    parser.add_argument("--music-seeds", type=lambda t: [int(v) for v in t.split(",") if v], default=[],
                        help="more design seeds for the music rows' correlations, comma-separated (the row's own is 0)")
    parser.add_argument("--refine-song", default="dance_128")
    parser.add_argument("--named-song", default="sections_126")
    parser.add_argument("--scale", type=lambda t: [int(v) for v in t.split(",") if v], default=[10, 200],
                        help="swarm sizes for the design-time row")
    parser.add_argument("--parts", default="music,calm_explosive,demo,named,refine,scale,render",
                        help="which rows to run")
    args = parser.parse_args()
    unknown = sorted(set(args.families) - set(FAMILIES))
    if unknown:
        parser.error(f"unknown families {', '.join(unknown)}; known: {', '.join(FAMILIES)}")
    wanted = set(args.parts.split(","))
    revisions = [Revision(swarmgpt, "today")]
    if args.baseline:
        revisions.append(Revision(load_baseline(args.baseline), args.baseline))
    paths = songs()
    out: dict = {"bench": "choreo", "machine": f"{platform.processor() or platform.machine()}, "
                 f"{os.cpu_count()} cores, shared with other work", "settings": vars(args), "revisions": {}}
    for rev in revisions:
        row: dict = {}
        started = time.perf_counter()
        if "music" in wanted:
            row["music"] = [music_row(rev, name, path, seeds=args.music_seeds) for name, path in paths.items()]
            by = {r["song"]: r for r in row["music"]}
            row["lively_vs_slow"] = round(by["dance_128"]["mean_speed"] / max(by["ballad_72"]["mean_speed"], 1e-6), 2)
            print(json.dumps({rev.name: {"music": row["music"], "lively_vs_slow": row["lively_vs_slow"]}}), flush=True)
        if "calm_explosive" in wanted:
            row["calm_explosive"] = scoped_speeds(rev, paths["demo"], CALM_EXPLOSIVE)
            scopes = row["calm_explosive"]["scopes"]
            if "chorus" in scopes and "opening" in scopes:
                row["calm_explosive"]["chorus_over_opening"] = round(
                    scopes["chorus"]["mean_speed"] / max(scopes["opening"]["mean_speed"], 1e-6), 2)
            print(json.dumps({rev.name: {"calm_explosive": row["calm_explosive"]}}), flush=True)
        if "demo" in wanted:
            from swarmgpt.cli.show_cmd import DEMO_PROMPT

            row["demo"] = scoped_speeds(rev, paths["demo"], DEMO_PROMPT)
            print(json.dumps({rev.name: {"demo": row["demo"]}}), flush=True)
        if "named" in wanted:
            row["named"] = [named_row(rev, paths[args.named_song], item) for item in held_out("named_motion", args.named)]
            row["named_share"] = round(float(np.mean([r["ok"] for r in row["named"]])), 3)
            print(json.dumps({rev.name: {"named": row["named"], "named_share": row["named_share"]}}), flush=True)
        if "refine" in wanted:
            phrases = {f: held_out(f, args.per_family) for f in args.families}
            row["refine"] = refinement_rows(rev, paths[args.refine_song], phrases)
            row["refine_summary"] = family_summary(row["refine"])
            print(json.dumps({rev.name: {"refine_summary": row["refine_summary"]}}), flush=True)
        if "scale" in wanted:
            analysis = rev.analyse(paths["demo"])
            row["scale"] = {}
            for n in args.scale:
                _, seconds = rev.design(analysis, rev.config(n), NEUTRAL)
                row["scale"][str(n)] = round(seconds, 1)
                print(json.dumps({rev.name: {"design_seconds_at": {n: round(seconds, 1)}}}), flush=True)
        row["seconds"] = round(time.perf_counter() - started, 1)
        out["revisions"][rev.name] = row
    if "render" in wanted:
        out["render"] = render_rows(revisions, paths["demo"], args.scale)
        print(json.dumps({"render": out["render"]}), flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
