"""Where generated kernels are kept, named without importing numba or sympy (the
first-run test of :mod:`nlverify.sim.background` reads it before either is imported)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """Where generated kernels are kept (outside the installed package):
    ``$NLVERIFY_CACHE_DIR``, else ``$XDG_CACHE_HOME/nlverify``, else
    ``~/.cache/nlverify``."""
    if os.environ.get("NLVERIFY_CACHE_DIR"):
        return Path(os.environ["NLVERIFY_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "nlverify"
