"""Benchmark: how well are a person's words read? The brief's lexicon (today and a baseline
revision, side by side in one process) and, with ``--model``, a grammar-constrained
classification by a language model (the embedded SmolLM2-135M unless ``--backend`` names
another), on the same refinement paraphrases.

Phrases: the held-out third of ``tests/data/paraphrases.json`` (never used to tune the lexicon)
and the sets of ``tests/data/paraphrases_written_later.json`` (each read once before the lexicon
was changed for it; its ``about`` has those first figures). A phrase counts when its reading
holds the family's change and not its opposite (:func:`swarmgpt.choreo.brief.holds`); the model
counts when it names the family among the twelve and "none".

    .venv/bin/python bench/reader.py [--baseline 494b356] [--model] [--model-per-family 5]

Also the scoped changes, scopes, moods and named or refused motions written later (``design_phrases``).
Prints one JSON document: per phrase set, per revision, share read per family and overall.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "bench")]

from baseline import load_baseline  # noqa: E402

import swarmgpt  # noqa: E402
from swarmgpt.choreo.backends import backend_from_spec  # noqa: E402

DATA = ROOT / "tests" / "data"
#: The change families and the words the model chooses among.
LABELS = {"faster": "faster", "slower": "slower", "higher": "higher", "lower": "lower",
          "wider": "wider apart", "tighter": "closer together", "less_circling": "less spinning",
          "more_circling": "more spinning", "more_variety": "more variety", "less_variety": "less variety",
          "bigger": "bigger moves", "smaller": "smaller moves"}
MODEL_SYSTEM = ("You read what a person wants changed in a drone show. Answer with the one change "
                "they ask for, or none. Examples: 'it drags' -> faster; 'too close to the floor' -> "
                "higher; 'they are cramped' -> wider apart; 'it makes me dizzy' -> less spinning; "
                "'boring' -> more variety; 'too chaotic' -> less variety; 'too subtle' -> bigger moves.")


def phrase_sets() -> dict[str, dict[str, list[str]]]:
    """Phrase set name -> family -> phrases."""
    main = json.loads((DATA / "paraphrases.json").read_text())
    every = main["held_out_every"]
    sets = {"held_out": {f: [p for k, p in enumerate(main["families"][f]["phrases"]) if k % every == every - 1]
                         for f in LABELS}}
    later = json.loads((DATA / "paraphrases_written_later.json").read_text())
    sets.update({f"written_later_{name}": phrases for name, phrases in later["sets"].items()})
    return sets


def expectations() -> dict[str, dict]:
    main = json.loads((DATA / "paraphrases.json").read_text())
    return {f: main["families"][f]["expect"] for f in LABELS}


def lexicon_scores(pkg, phrases: dict[str, list[str]], expect: dict[str, dict]) -> dict:
    brief = importlib.import_module(f"{pkg.__name__}.choreo.brief")
    out, misses, hits = {}, [], 0
    for family, texts in phrases.items():
        e = expect[family]
        read = [brief.holds(brief.read_request(t), e["kind"], e["measure"], e["direction"]) for t in texts]
        out[family] = round(sum(read) / len(read), 3)
        hits += sum(read)
        misses += [f"{family}: {t}" for t, ok in zip(texts, read) if not ok]
    total = sum(len(t) for t in phrases.values())
    return {"share": round(hits / total, 3), "phrases": total, "per_family": out, "missed": misses}


def later_scores(pkg) -> dict:
    """Share read of the scoped changes, scopes, moods and motions written later."""
    brief = importlib.import_module(f"{pkg.__name__}.choreo.brief")
    later = json.loads((DATA / "paraphrases_written_later.json").read_text())
    read, holds = brief.read_request, brief.holds
    hits = {
        "scoped_changes": [holds(read(t), "change", m, d, scope=s) for t, m, d, s in later["scoped_changes"]],
        "scopes": [holds(read(t), "change", scope=s) for t, s in later["scopes"]],
        "moods": [holds(read(t), "energy", scope=s, level=level) for t, level, s in later["moods"]],
        "motions": [holds(read(t), kind, primitive=p, scope=s)
                    for kind, items in later["motions"].items() for t, p, s in items],
    }
    return {name: {"share": round(sum(h) / len(h), 3), "phrases": len(h)} for name, h in hits.items()}


def model_scores(backend, phrases: dict[str, list[str]], per_family: int) -> dict:
    choices = [*LABELS.values(), "none"]
    schema = {"type": "object", "properties": {"change": {"type": "string", "enum": choices}},
              "required": ["change"]}
    rows, started = [], time.perf_counter()
    for family, texts in phrases.items():
        for text in texts[:per_family]:
            answer = backend.complete([{"role": "system", "content": MODEL_SYSTEM},
                                       {"role": "user", "content": text}], schema)
            said = json.loads(answer.text)["change"]
            rows.append({"family": family, "request": text, "said": said, "ok": said == LABELS[family]})
    return {"share": round(sum(r["ok"] for r in rows) / len(rows), 3), "phrases": len(rows),
            "chance": round(1 / len(choices), 3), "seconds_each": round((time.perf_counter() - started) / len(rows), 2),
            "model": backend.model_name, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", default="494b356", help="git revision to run side by side ('' for none)")
    parser.add_argument("--model", action="store_true", help="also run the grammar-constrained model classification")
    parser.add_argument("--model-per-family", type=int, default=5, help="phrases per family and set for the model")
    parser.add_argument("--backend", default="local", help="model backend spec, as `swarmgpt create --backend`")
    args = parser.parse_args()
    revisions = {"today": swarmgpt}
    if args.baseline:
        revisions[args.baseline] = load_baseline(args.baseline)
    expect, sets = expectations(), phrase_sets()
    out: dict = {"bench": "reader", "settings": vars(args), "sets": {}}
    backend = backend_from_spec(args.backend) if args.model else None
    for name, phrases in sets.items():
        row = {rev: lexicon_scores(pkg, phrases, expect) for rev, pkg in revisions.items()}
        if backend is not None:
            row["model"] = model_scores(backend, phrases, args.model_per_family)
        out["sets"][name] = row
        print(json.dumps({name: {k: v["share"] for k, v in row.items()}}), file=sys.stderr, flush=True)
    out["design_phrases"] = {rev: later_scores(pkg) for rev, pkg in revisions.items()}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
