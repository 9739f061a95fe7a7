"""Specs validated before: ``nlverify validate`` of a spec it has validated already, under
the same code, answers from a memo instead of building the model again.

Building the model is what takes validate's time (sympy alone imports in half a second),
and a spec's validity is a function of its content (its text and the LTI files it
reads: :attr:`~nlverify.spec.load.LoadedSpec.hash`) and of the code that judges it. The
memo is one empty file a spec, named by both, under the cache directory: the code's
name is the path, size and modification time of every module of nlverify and of the
libraries that build a model (an edit or an upgrade renames it), and the memo of
earlier code is removed when the first spec is remembered under new code. Only specs
found valid are kept: a spec found invalid is judged again, with its error and line,
every time. The memo is an optimisation: a cache directory that cannot be written or
read means validating in full, never a different answer.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import shutil
import sys
from pathlib import Path

from nlverify.sim.cache_location import cache_dir
from nlverify.spec.load import LoadedSpec

MODEL_LIBRARIES = ("sympy", "numpy", "scipy", "pydantic", "mpmath", "yaml")
"""The libraries whose version a model and its checks' vetting depend on."""


def _code_name() -> str:
    """The name of the code that validates: nlverify's modules and the libraries that
    build a model, each by path, size and modification time (found without importing
    them)."""
    import nlverify

    package = Path(nlverify.__file__).parent
    files = sorted(package.rglob("*.py"))
    for library in MODEL_LIBRARIES:
        found = importlib.util.find_spec(library)
        if found is not None and found.origin:
            files.append(Path(found.origin))
    digest = hashlib.sha256(sys.version.encode())
    for file in files:
        with contextlib.suppress(OSError):
            stat = file.stat()
            digest.update(f"{file}\0{stat.st_size}\0{stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()[:24]


def _memo() -> Path:
    return cache_dir() / "validated" / _code_name()


def seen(loaded: LoadedSpec) -> bool:
    """Whether this spec's content was found valid under this code before."""
    try:
        return (_memo() / loaded.hash).is_file()
    except OSError:
        return False


def remember(loaded: LoadedSpec) -> None:
    """Keep that this spec's content is valid under this code (the memo of other code is
    removed); a cache directory that cannot be written is left as it is."""
    memo = _memo()
    with contextlib.suppress(OSError):
        if not memo.is_dir():
            for stale in memo.parent.glob("*"):
                shutil.rmtree(stale, ignore_errors=True)
        memo.mkdir(parents=True, exist_ok=True)
        (memo / loaded.hash).touch()


__all__ = ["MODEL_LIBRARIES", "remember", "seen"]
