"""swarmgpt: a song and a few sentences become a safe, flyable drone-swarm show."""

import os as _os
from pathlib import Path as _Path

__version__ = "0.1.0"

#: Where swarmgpt keeps caches (analyses, numba and JAX compilations), override with
#: ``SWARMGPT_CACHE``.
CACHE_DIR = _Path(_os.environ.get("SWARMGPT_CACHE") or
                  _Path(_os.environ.get("XDG_CACHE_HOME") or _Path.home() / ".cache") / "swarmgpt")

# crazyflow raises at import when scipy was imported without the array API switch, and librosa's
# numba kernels take ~20 s to compile unless cached: both must be set before those imports.
_os.environ.setdefault("SCIPY_ARRAY_API", "1")
_os.environ.setdefault("NUMBA_CACHE_DIR", str(CACHE_DIR / "numba"))
_os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(CACHE_DIR / "jax"))
_os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# XLA logs an "AOT result ... machine type" error line for every entry it loads from the
# persistent compilation cache on these CPUs (tuning flags differ, the ISA does not): hundreds
# of lines of noise per run. Real failures still raise Python exceptions.
_os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

#: Bytes a loop may move for XLA's CPU backend to compile it whole (with no library call in it)
#: rather than dispatch each operation of its body separately: the safety solver's iteration
#: loop is far above XLA's own threshold and spent much of each iteration on dispatch. Compiled
#: whole, an iteration takes 16 % less time (bench/xla_loops.py: 17.9 → 15.1 µs). XLA reads its
#: flags once, when JAX starts its CPU client at its first computation, so this is set here, at
#: import (imported after a JAX computation has run, it has no effect and the filter is slower).
#: A user's own ``xla_backend_extra_options`` in ``XLA_FLAGS`` wins, and
#: ``SWARMGPT_XLA_DEFAULTS=1`` keeps XLA's defaults.
XLA_SMALL_LOOP_BYTES = 1_000_000_000
if not _os.environ.get("SWARMGPT_XLA_DEFAULTS") and "xla_backend_extra_options" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = " ".join(filter(None, [
        _os.environ.get("XLA_FLAGS"),
        f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={XLA_SMALL_LOOP_BYTES}"]))
