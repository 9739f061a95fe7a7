"""LTI operators read from files: ``{from: plant.json}`` in a spec, for systems made with
python-control (which has no file format of its own).

The format (``nlverify linear --export`` writes it) is a JSON object with the matrices
``A``, ``B``, ``C`` and optionally ``D`` (lists of rows) and ``dt`` (0 or absent for a
continuous system; the spec's operators are continuous), optionally ``inputs``,
``outputs`` and ``states`` (names); python-control reads it back with
``control.ss(d["A"], d["B"], d["C"], d["D"], d["dt"])``. A file holding several systems
names them at the top level (``{"plant": {...}, "loop": {...}}``) and the spec picks one
with ``system:``. A ``.npz`` file (``numpy.savez``) holds the arrays ``A``, ``B``, ``C``
and optionally ``D`` and ``dt``. Paths are relative to the spec file's folder.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path as FsPath
from typing import Any

from nlverify.spec.yamlsafe import Path

FORMAT = "nlverify-lti/1"  # the "format" an exported file declares
MAX_FILE_BYTES = 1 << 20  # numbers only: a loop of a few hundred states
_KEYS = frozenset({"from", "system"})
_LTI_FIELDS = frozenset({"P", "C", "C_P", "P0", "C0", "controller"})
_MATRICES = ("A", "B", "C", "D")


class LTIFileError(ValueError):
    """A file named by ``from:`` that cannot be used, with the spec path it was named at."""

    def __init__(self, message: str, path: Path) -> None:
        super().__init__(message)
        self.message = message
        self.path = path


def resolve_lti_files(tree: Any, spec_file: str, read: list[str] | None = None,
                      path: Path = ()) -> Any:
    """The tree with every ``{from: FILE[, system: NAME]}`` mapping replaced by the
    ``{ss: {A, B, C, D}}`` it reads (the YAML's own keys stay where they were); ``read``
    collects "FILE sha256" of each file, for the spec's content hash.

    Raises
    ------
    LTIFileError
        For a file that is missing, unreadable, not of the format, or a discrete system.
    """
    if isinstance(tree, dict):
        if _lti_place(path) and isinstance(tree.get("from"), str):
            rest = {k: v for k, v in tree.items() if k not in _KEYS}  # a controller's sampling
            return {"ss": _read(tree, spec_file, path, read), **rest}
        return {k: resolve_lti_files(v, spec_file, read, (*path, k)) for k, v in tree.items()}
    if isinstance(tree, list):
        return [resolve_lti_files(v, spec_file, read, (*path, i)) for i, v in enumerate(tree)]
    return tree


def schema_properties() -> dict[str, Any]:
    """The JSON Schema of ``from`` and ``system``, for the LTI operators of the spec's
    schema (the loader reads them before the models see the spec)."""
    return {"from": {"type": "string", "description": "an LTI file (JSON or .npz, relative "
                     "to the spec) with the matrices A, B, C, D (docs/linear.md)"},
            "system": {"type": "string",
                       "description": "the system of a file holding several"}}


def _lti_place(path: Path) -> bool:
    """Whether the spec has an LTI operator at ``path``: the fields of type LTI or
    Operator in :mod:`nlverify.spec.models` (the controller among them), a λ basis item."""
    if not path:
        return False
    if isinstance(path[-1], int):
        return len(path) > 1 and path[-2] == "basis"
    return path[-1] in _LTI_FIELDS


def _read(node: dict[str, Any], spec_file: str, path: Path, read: list[str] | None
          ) -> dict[str, Any]:
    name = node["from"]
    file = FsPath(name) if FsPath(name).is_absolute() else FsPath(spec_file).parent / name
    where = (*path, "from")
    if not file.is_file():
        raise LTIFileError(f"no such file '{name}' (looked for {file})", where)
    if file.stat().st_size > MAX_FILE_BYTES:
        raise LTIFileError(f"'{name}' is larger than {MAX_FILE_BYTES} bytes", where)
    data = _npz(file, where) if file.suffix == ".npz" else _json(file, name, where)
    if read is not None:
        read.append(f"{name} {hashlib.sha256(file.read_bytes()).hexdigest()}")
    system = node.get("system")
    if system is not None:
        if not isinstance(system, str) or not isinstance(data.get(system), dict):
            named = sorted(k for k, v in data.items() if isinstance(v, dict))
            raise LTIFileError(f"'{name}' has no system {system!r} (it has: "
                               f"{', '.join(named) or 'none'})", (*path, "system"))
        data = data[system]
    missing = [k for k in _MATRICES[:3] if k not in data]
    if missing:
        raise LTIFileError(f"'{name}' has no {', '.join(missing)}: an LTI file holds the "
                           "matrices A, B, C (and D, dt) of x' = A x + B u, y = C x + D u"
                           + ("; name the system with 'system:'" if system is None and
                              any(isinstance(v, dict) for v in data.values()) else ""), where)
    dt = data.get("dt") or 0
    if not isinstance(dt, int | float) or isinstance(dt, bool) or not math.isfinite(dt):
        raise LTIFileError(f"'{name}': dt must be a number, got {dt!r}", where)
    if dt != 0:
        raise LTIFileError(f"'{name}' is a discrete-time system (dt = {dt:g}); a spec's LTI "
                           "operators are continuous (sample the controller with "
                           "controller.sampling)", where)
    return {k: _matrix(data[k], name, k, where) for k in _MATRICES if k in data}


def _json(file: FsPath, name: str, where: Path) -> dict[str, Any]:
    try:
        data = json.loads(file.read_bytes())
    except (OSError, UnicodeDecodeError) as exc:
        raise LTIFileError(f"cannot read '{name}' ({exc})", where) from None
    except json.JSONDecodeError as exc:
        raise LTIFileError(f"'{name}' is not JSON (line {exc.lineno}: {exc.msg})",
                           where) from None
    if not isinstance(data, dict):
        raise LTIFileError(f"'{name}' must hold a JSON object, not a {type(data).__name__}",
                           where)
    return data


def _npz(file: FsPath, where: Path) -> dict[str, Any]:
    import numpy as np

    try:
        with np.load(file, allow_pickle=False) as arrays:
            return {k: arrays[k].tolist() for k in arrays.files}
    except (OSError, ValueError) as exc:
        raise LTIFileError(f"cannot read '{file.name}' as .npz ({exc})", where) from None


def _matrix(value: Any, name: str, key: str, where: Path) -> list[list[float]]:
    """A matrix as lists of rows of numbers (a scalar is 1x1)."""
    rows = [[value]] if isinstance(value, int | float) else value
    if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for r in rows for v in r):
        raise LTIFileError(f"'{name}': {key} must be a list of rows of finite numbers", where)
    return rows
