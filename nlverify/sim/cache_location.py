"""nlverify's cache directory (generated kernels, the memo of specs validated), named
without importing numba or sympy (the first-run test of :mod:`nlverify.sim.background`
reads it before either is imported)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path:
    """nlverify's cache directory, outside the installed package (kernels go to its
    ``kernels`` folder, the memo of specs validated to ``validated``):
    ``$NLVERIFY_CACHE_DIR``, else ``$XDG_CACHE_HOME/nlverify``, else
    ``~/.cache/nlverify``."""
    if os.environ.get("NLVERIFY_CACHE_DIR"):
        return Path(os.environ["NLVERIFY_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "nlverify"
