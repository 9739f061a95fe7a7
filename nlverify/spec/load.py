"""Load a spec file: safe YAML, pydantic validation, errors mapped to file:line:col."""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import os
import stat
import typing
from collections.abc import Iterator
from pathlib import Path as FsPath
from typing import Any

import pydantic

from nlverify.errors import SpecError
from nlverify.spec import models
from nlverify.spec.lti_file import LTIFileError, resolve_lti_files
from nlverify.spec.models import Spec
from nlverify.spec.yamlsafe import MAX_BYTES, Marks, Path, format_path, load_yaml


@dataclasses.dataclass(frozen=True)
class LoadedDocument:
    """A validated YAML document (a spec, a campaign) with the text it came from, its
    content hash and line marks, which locate errors as file:line:col."""

    text: str
    file: str
    marks: Marks

    @property
    def hash(self) -> str:
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    def locate(self, path: Path) -> tuple[int | None, int | None]:
        """Line and column of the longest known prefix of ``path``."""
        for end in range(len(path), -1, -1):
            mark = self.marks.get(tuple(path[:end]))
            if mark is not None:
                return mark
        return None, None

    def error(self, message: str, path: Path, hint: str = "") -> SpecError:
        line, col = self.locate(path)
        return SpecError(message, file=self.file, line=line, col=col, field=format_path(path),
                         hint=hint)


@dataclasses.dataclass(frozen=True)
class LoadedSpec(LoadedDocument):
    """A validated spec with the text it came from, its content hash and line marks;
    ``included`` names the LTI files it reads (``{from: FILE}``) with their sha256, which
    the hash covers too: a changed file is another spec version."""

    spec: Spec
    included: tuple[str, ...] = ()

    @property
    def hash(self) -> str:
        if not self.included:
            return super().hash
        content = "\n".join((self.text, *self.included))
        return hashlib.sha256(content.encode("utf-8")).hexdigest()


def load_spec_file(path: str | FsPath) -> LoadedSpec:
    """Read and validate a spec file.

    Raises
    ------
    SpecError
        With the file, line, column and field of the first problem.
    """
    return load_spec_text(read_input_file(path), str(path))


def read_input_file(path: str | FsPath, what: str = "spec") -> bytes:
    """The bytes of an input file (a spec or a campaign), at most one past the size cap.

    Raises
    ------
    SpecError
        When the file is missing, a directory, a device or a pipe, or cannot be read.
    """
    file = str(path)
    try:
        # Refuse devices and pipes before opening them (/dev/zero never ends, a FIFO blocks),
        # and read at most one byte past the cap: a 10 GB file costs no memory.
        if FsPath(path).exists() and not FsPath(path).is_dir() and \
                not stat.S_ISREG(os.stat(path).st_mode):
            raise SpecError("is not a regular file (a device or a pipe?)", file=file)
        with open(path, "rb") as fh:
            return fh.read(MAX_BYTES + 1)
    except IsADirectoryError:
        raise SpecError(f"is a directory, not a {what} file", file=file) from None
    except FileNotFoundError:
        raise SpecError("no such file", file=file) from None
    except OSError as exc:
        raise SpecError(f"cannot read the file ({exc.strerror})", file=file) from None


def load_spec_text(data: bytes | str, file: str = "<spec>") -> LoadedSpec:
    """Validate spec text (bytes or str) as if read from ``file``."""
    tree, marks = load_yaml(data, file)
    text = data.decode("utf-8") if isinstance(data, bytes) else data
    if "nlverify" not in tree:
        raise SpecError("missing the format version: add 'nlverify: 1' at the top",
                        file=file, line=1, field="nlverify")
    if tree["nlverify"] != 1:
        raise SpecError(f"unsupported format version {tree['nlverify']!r}; this tool reads "
                        "'nlverify: 1'", file=file, line=marks.get(("nlverify",), (1, 1))[0],
                        field="nlverify")
    included: list[str] = []
    try:
        tree = resolve_lti_files(tree, file, included)
    except LTIFileError as exc:
        line, col = LoadedDocument(text, file, marks).locate(exc.path)
        raise SpecError(exc.message, file=file, line=line, col=col,
                        field=format_path(exc.path)) from None
    try:
        spec = Spec.model_validate(tree)
    except pydantic.ValidationError as exc:
        raise validation_error(exc, tree, marks, file) from None
    return LoadedSpec(text=text, file=file, marks=marks, spec=spec, included=tuple(included))


def validate_part(loaded: LoadedSpec, model: type[pydantic.BaseModel], data: Any,
                  prefix: Path) -> Any:
    """Validate ``data`` (the part of the spec at ``prefix``) with ``model``.

    For models outside :class:`Spec`, such as a check's options under
    ``checks: {name: {...}}``; errors carry the file, line and field like any other.
    """
    try:
        return model.model_validate(data)
    except pydantic.ValidationError as exc:
        raise validation_error(exc, data, loaded.marks, loaded.file, prefix, model) from None


def validation_error(exc: pydantic.ValidationError, tree: Any, marks: Marks, file: str,
                     prefix: Path = (), model: type[pydantic.BaseModel] | None = None
                     ) -> SpecError:
    """The one pydantic error that best explains ``exc``, as a located :class:`SpecError`."""
    errors = exc.errors(include_url=False)
    # Prefer the error on the deepest real path (union branches report noise at shallower
    # ones); at equal depth an unknown field beats a missing one: a typo causes both, and
    # "unknown field 'controler' (did you mean 'controller'?)" names the cause.
    error = max(errors, key=lambda e: (_real_depth(e["loc"], tree),
                                       e["type"] == "extra_forbidden", -errors.index(e)))
    loc = _clean_loc(error["loc"], tree)
    full = (*prefix, *loc)
    line, col = None, None
    for end in range(len(full), -1, -1):
        if tuple(full[:end]) in marks:
            line, col = marks[tuple(full[:end])]
            break
    message, hint = _message(dict(error), loc, tree, model)
    return SpecError(message, file=file, line=line, col=col, field=format_path(full),
                     hint=hint)


def _clean_loc(loc: tuple[Any, ...], tree: Any) -> Path:
    """Drop pydantic's union-branch labels ('L', 'ode', 'list[...]', 'str', ...)."""
    out: list[str | int] = []
    node = tree
    for part in loc:
        if isinstance(node, dict) and isinstance(part, str) and part in node:
            out.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            out.append(part)
            node = node[part]
        elif isinstance(node, dict) and isinstance(part, str) and not _is_branch_label(part):
            out.append(part)  # a missing or misspelled field
            node = None
    return tuple(out)


# A union of models (``Expr | FunctionDef``) labels its branches with the class names.
_MODEL_NAMES = frozenset(name for name, value in vars(models).items()
                         if isinstance(value, type) and issubclass(value, pydantic.BaseModel))


def _is_branch_label(part: str) -> bool:
    return (part in {"L", "ode", "str", "float", "int", "function-after", "literal"}
            or part in _MODEL_NAMES
            or "[" in part or part.startswith(("function-", "literal[", "Annotated")))


def _real_depth(loc: tuple[Any, ...], tree: Any) -> int:
    return len(_clean_loc(loc, tree))


def _message(error: dict[str, Any], loc: Path, tree: Any,
             model: type[pydantic.BaseModel] | None = None) -> tuple[str, str]:
    kind = error["type"]
    hint = ""
    if kind == "extra_forbidden":
        name = loc[-1] if loc else "?"
        siblings = _allowed_siblings(loc, model, tree)
        close = difflib.get_close_matches(str(name), siblings, n=1)
        hint = f"did you mean '{close[0]}'?" if close else (
            f"allowed here: {', '.join(sorted(siblings))}" if siblings else "")
        return f"unknown field '{name}'", hint
    if kind == "missing":
        return f"missing required field '{loc[-1] if loc else '?'}'", ""
    msg = str(error["msg"])
    msg = msg.removeprefix("Value error, ").removeprefix("Assertion failed, ")
    if kind == "string_pattern_mismatch":
        pattern = str((error.get("ctx") or {}).get("pattern", ""))
        msg = (f"expected a plain name (letters, digits and _, not starting with a digit), got "
               f"{_describe_input(error.get('input'))}" if pattern.startswith("^[A-Za-z_]")
               else f"{_describe_input(error.get('input'))} is not of the allowed form "
               f"{pattern}")
    if kind in ("float_type", "float_parsing") or kind.startswith("finite"):
        msg = f"expected a finite number, got {_describe_input(error.get('input'))}"
    if kind == "literal_error":
        msg = f"{msg}, got {_describe_input(error.get('input'))}"
    bounds = {"greater_than": "greater than", "greater_than_equal": "at least",
              "less_than": "less than", "less_than_equal": "at most"}
    if kind in bounds:
        limit = next(iter((error.get("ctx") or {}).values()), "?")
        msg = f"expected a number {bounds[kind]} {limit}, got {_describe_input(error.get('input'))}"
    if kind in ("list_type", "dict_type", "model_type", "model_attributes_type", "int_type",
                "int_parsing", "bool_type", "bool_parsing", "string_type"):
        msg = f"{msg}, got {_describe_input(error.get('input'))}"
    return msg, hint


def _describe_input(value: Any) -> str:
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return repr(value)


def _allowed_siblings(loc: Path, root: type[pydantic.BaseModel] | None = None,
                      tree: Any = None) -> list[str]:
    model: type[pydantic.BaseModel] | None = root or Spec
    node = tree
    for part in loc[:-1]:
        node = node.get(part) if isinstance(node, dict) else (
            node[part] if isinstance(node, list) and isinstance(part, int)
            and 0 <= part < len(node) else None)
        if model is None or isinstance(part, int):
            continue
        field = model.model_fields.get(str(part))
        if field is None:
            by_alias = {f.alias: f for f in model.model_fields.values() if f.alias}
            field = by_alias.get(str(part))
        model = _model_of(field.annotation, node) if field else None
    if model is None:
        return []
    return [f.alias or n for n, f in model.model_fields.items()]


def _fields(model: type[pydantic.BaseModel]) -> set[str]:
    return {f.alias or n for n, f in model.model_fields.items()}


def _model_of(annotation: Any, data: Any = None) -> type[pydantic.BaseModel] | None:
    """The model an annotation holds; of a union's models, the one that fits ``data`` best."""
    candidates = list(_models_in(annotation))
    if not candidates:
        return None
    keys = set(data) if isinstance(data, dict) else set()
    return max(candidates, key=lambda m: (len(keys & _fields(m)), -candidates.index(m)))


def _models_in(annotation: Any) -> Iterator[type[pydantic.BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        yield annotation
        return
    for arg in typing.get_args(annotation):
        yield from _models_in(arg)
