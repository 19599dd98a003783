"""The page's JavaScript packages, served by our own server (never from a CDN).

``scripts/setup.sh`` installs them from the npm registry into ``web/node_modules`` (see
``web/package.json``): three.js for the viewer, swagger-ui-dist for the interactive API docs at
``/docs``. The server serves only the files in :data:`VENDOR_FILES`, from the first of:

1. ``swarmgpt/web/static/vendor/<package>/`` — filled by ``python -m swarmgpt.web.vendor`` (for
   an installed, non-editable package that has no repository next to it);
2. ``<repository>/web/node_modules/<package>/``.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

#: Files of each npm package that the pages load (three.module.js imports three.core.js).
VENDOR_FILES = {
    "three": ("build/three.module.js", "build/three.core.js",
              "examples/jsm/controls/OrbitControls.js"),
    "swagger-ui": ("swagger-ui-bundle.js", "swagger-ui.css", "favicon-32x32.png"),
}
#: The npm package behind each served name.
NPM_NAMES = {"three": "three", "swagger-ui": "swagger-ui-dist"}
STATIC_DIR = Path(__file__).parent / "static"
COPIED = STATIC_DIR / "vendor"
NODE_MODULES = Path(__file__).resolve().parents[3] / "web" / "node_modules"


def package_dir(package: str) -> Path | None:
    """The folder holding every served file of ``package``, or None when it is missing."""
    for candidate in (COPIED / package, NODE_MODULES / NPM_NAMES[package]):
        if all((candidate / name).is_file() for name in VENDOR_FILES[package]):
            return candidate
    return None


def copy_packages(source: Path = NODE_MODULES, target: Path = COPIED) -> list[Path]:
    """Copy :data:`VENDOR_FILES` from npm-installed packages into the static folder."""
    copied = []
    for package, files in VENDOR_FILES.items():
        root = source / NPM_NAMES[package]
        missing = [name for name in files if not (root / name).is_file()]
        if missing:
            raise FileNotFoundError(f"{root}: missing {', '.join(missing)}; run `npm install` in web/")
        for name in files:
            (target / package / name).parent.mkdir(parents=True, exist_ok=True)
            copied.append(Path(shutil.copy2(root / name, target / package / name)))
    return copied


if __name__ == "__main__":
    try:
        for path in copy_packages(Path(sys.argv[1]) if len(sys.argv) > 1 else NODE_MODULES):
            print(path)
    except FileNotFoundError as exc:
        sys.exit(f"error: {exc}")
