"""Where the shipped specs are: package data in ``nlverify/specs`` (the repository's
``specs/`` folder), so that an installed nlverify finds them from any folder."""

from __future__ import annotations

from pathlib import Path

SPECS_DIR = Path(__file__).resolve().parent.parent / "specs"
BENCH_SPEC = SPECS_DIR / "appendixA-model-follower.yaml"
"""The spec of ``nlverify bench``: the Appendix A model follower."""
