"""An earlier revision of swarmgpt, importable beside today's code in the same process.

Benchmarks compare today's code with a baseline side by side, in one process (same machine
state, same JIT and caches warmed the same way)::

    from baseline import load_baseline
    old = load_baseline("main~5")            # any git revision
    old.safety.filter_reference(...)         # the revision's own code, imported as swarmgpt_<sha>

``load_baseline`` extracts ``src/swarmgpt`` at that revision (``git archive``) into
``~/.cache/swarmgpt/baselines/<sha>/`` once, renames the package to ``swarmgpt_<sha>`` (every
``swarmgpt`` module reference in its sources) and imports it. Nothing in the working tree
changes. Data types differ between revisions: pass plain arrays, or build inputs with the
baseline's own constructors (``old.config.load_config``, ``old.safety.scenes``).
"""

from __future__ import annotations

import importlib
import io
import re
import subprocess
import sys
import tarfile
from pathlib import Path
from types import ModuleType

REPOSITORY = Path(__file__).resolve().parents[1]
CACHE = Path.home() / ".cache" / "swarmgpt" / "baselines"
#: ``swarmgpt`` as a module name: followed by a dot, a space or a quote (imports, module
#: strings), never as part of a longer word.
_MODULE_NAME = re.compile(r"(?<![\w-])swarmgpt(?=[.\s\"'])")


def resolve(revision: str) -> str:
    """The full commit hash of ``revision``."""
    return subprocess.run(["git", "rev-parse", "--verify", f"{revision}^{{commit}}"], cwd=REPOSITORY,
                          check=True, capture_output=True, text=True).stdout.strip()


def _extract(commit: str, alias: str) -> Path:
    root = CACHE / commit[:12]
    package = root / alias
    if (package / "__init__.py").is_file():
        return root
    archive = subprocess.run(["git", "archive", "--format=tar", commit, "src/swarmgpt"],
                             cwd=REPOSITORY, check=True, capture_output=True).stdout
    staging = root.with_name(root.name + ".partial")
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        for member in tar.getmembers():
            if not member.isfile():
                continue
            relative = Path(member.name).relative_to("src/swarmgpt")
            target = staging / alias / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            data = tar.extractfile(member).read()
            if target.suffix == ".py":
                data = _MODULE_NAME.sub(alias, data.decode("utf-8")).encode("utf-8")
            target.write_bytes(data)
    staging.replace(root)
    return root


def load_baseline(revision: str) -> ModuleType:
    """Import swarmgpt as it was at ``revision``; returns its top-level package (with
    ``config``, ``safety``, ``motion``, ``music``, ``choreo`` … imported)."""
    commit = resolve(revision)
    alias = f"swarmgpt_{commit[:8]}"
    root = _extract(commit, alias)
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    package = importlib.import_module(alias)
    for stage in ("config", "safety", "motion", "music", "choreo", "pipeline"):
        try:
            importlib.import_module(f"{alias}.{stage}")
        except ImportError:  # a stage the revision did not have yet
            continue
    return package
