"""Read YAML into plain Python data, remembering where every value stands.

Only the safe composer is used; nodes are turned into data here, not by a constructor, so
that tags, anchors, merge keys and duplicate keys can be refused with their position, and
YAML 1.1 scalar ambiguities never coerce a value silently. Anchors, tags and nesting depth
are refused on the event stream, before any node graph exists, so an alias bomb or a
10 000-deep list costs nothing. libyaml is used when PyYAML has it (about ten times faster);
the size cap keeps even the pure-Python parser well under a second.
"""

from __future__ import annotations

import math
import re
from typing import Any

import yaml

from nlverify.errors import SpecError

Path = tuple[str | int, ...]
Marks = dict[Path, tuple[int, int]]

MAX_BYTES = 32 * 1024  # a spec is a few KiB; this keeps every answer well under a second
MAX_DEPTH = 40
MAX_INT_DIGITS = 40  # longer integers are refused (Python caps int() at 4300 digits)

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

_INT = re.compile(r"[-+]?[0-9]+\Z")
_LEADING_ZERO = re.compile(r"[-+]?0[0-9]+\Z")
_HEX = re.compile(r"[-+]?0x[0-9a-fA-F]+\Z")
_FLOAT = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?\Z")
_SPECIAL_FLOAT = re.compile(r"[-+]?\.(inf|Inf|INF)\Z|\.(nan|NaN|NAN)\Z")
_YAML12_OCTAL = re.compile(r"[-+]?0o[0-7]+\Z")
_NONZERO_MANTISSA = re.compile(r"[^eE]*[1-9]")
_SEXAGESIMAL = re.compile(r"[-+]?[0-9][0-9_]*(:[0-5]?[0-9])+(\.[0-9_]*)?\Z")
_DATE = re.compile(r"[0-9]{4}-[0-9]{1,2}-[0-9]{1,2}([Tt ][0-9: .+\-Zz]*)?\Z")
_NUMBER_START = frozenset("+-.0123456789")
_YAML11_BOOL = frozenset(
    {"y", "Y", "yes", "Yes", "YES", "n", "N", "no", "No", "NO", "on", "On", "ON", "off", "Off",
     "OFF"}
)
_STR_TAG = "tag:yaml.org,2002:str"


def load_yaml(data: bytes | str, file: str, *, kind: str = "spec",
              starts: str = "'nlverify: 1'") -> tuple[Any, Marks]:
    """Parse one YAML document into dicts, lists and scalars plus a map path -> (line, col).

    ``kind`` and ``starts``: what the file is and how it begins, for the message about an
    empty file (a campaign file starts with 'nlverify: 1' and 'campaign: NAME').

    Raises
    ------
    SpecError
        For syntax errors and every construct the spec format refuses, with its position.
    """
    text = _decode(data, file)
    empty = SpecError(f"the file is empty; a {kind} starts with {starts}", file=file, line=1)
    if not text.strip():
        raise empty
    fields = _FieldTracker()
    try:
        _refuse_anchors_tags_and_depth(text, file, fields)
        nodes = list(yaml.compose_all(text, Loader=_Loader))
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        problem = exc.problem or exc.context or "invalid YAML"
        if "nesting depth" in problem:  # libyaml >= 0.2.5 scans ahead to its own cap
            raise SpecError(f"nested deeper than {MAX_DEPTH} levels", file=file, line=line,
                            col=col) from None
        raise SpecError(f"YAML syntax error: {problem}", file=file, line=line, col=col,
                        field=format_path(fields.path())) from None
    except yaml.reader.ReaderError as exc:
        line, col = _line_col(text, exc.position)
        code = exc.character if isinstance(exc.character, int) else ord(str(exc.character)[:1])
        raise SpecError(f"the control character U+{code:04X} is not allowed in YAML; is it a "
                        "text file?", file=file, line=line, col=col) from None
    except yaml.YAMLError as exc:
        raise SpecError(f"YAML error: {str(exc).splitlines()[0]}", file=file) from None
    except RecursionError:  # the nesting cap should make this unreachable; stay one line
        raise SpecError(f"nested deeper than {MAX_DEPTH} levels", file=file) from None
    if not nodes:
        raise empty
    if len(nodes) != 1:
        second = nodes[1].start_mark
        raise SpecError(
            f"the file holds {len(nodes)} YAML documents; a spec is exactly one (the second "
            "starts here)", file=file, line=second.line + 1, col=second.column + 1,
        )
    root = nodes[0]
    if not isinstance(root, yaml.MappingNode):
        raise SpecError(
            "the top level of a spec must be a mapping (key: value lines), not a "
            f"{'list' if isinstance(root, yaml.SequenceNode) else 'single value'}",
            file=file, line=root.start_mark.line + 1, col=root.start_mark.column + 1,
        )
    marks: Marks = {}
    return _Converter(file, marks).convert(root, (), 0), marks


def _decode(data: bytes | str, file: str) -> str:
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data
    if len(raw) > MAX_BYTES:
        raise SpecError(f"the file is larger than the limit of {MAX_BYTES} bytes for a spec",
                        file=file)
    if b"\x00" in raw:
        line, col = _line_col(raw, raw.index(b"\x00"))
        raise SpecError("the file contains a NUL byte; is it a text file?", file=file,
                        line=line, col=col)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line, col = _line_col(raw, exc.start)
        raise SpecError(f"the file is not valid UTF-8 (byte 0x{raw[exc.start]:02X} at offset "
                        f"{exc.start}); save it as UTF-8", file=file, line=line,
                        col=col) from None
    return text.removeprefix("\ufeff")


def _line_col(data: str | bytes, offset: int) -> tuple[int, int]:
    """1-based line and column (in characters, or bytes for bytes) of ``offset``."""
    newline = "\n" if isinstance(data, str) else b"\n"
    start = data.rfind(newline, 0, offset) + 1  # type: ignore[arg-type]
    return data.count(newline, 0, offset) + 1, offset - start + 1  # type: ignore[arg-type]


class _FieldTracker:
    """Follows the event stream to know which field the parser is in, so that a syntax
    error can name it."""

    def __init__(self) -> None:
        self.frames: list[list[Any]] = []  # [kind, key or index, expecting a key]

    def path(self) -> Path:
        return tuple(f[1] for f in self.frames if f[1] is not None)

    def feed(self, event: yaml.Event) -> None:
        if isinstance(event, yaml.MappingStartEvent):
            self.frames.append(["map", None, True])
        elif isinstance(event, yaml.SequenceStartEvent):
            self.frames.append(["seq", 0, False])
        elif isinstance(event, yaml.CollectionEndEvent):
            self.frames.pop()
            self._value_done()
        elif isinstance(event, yaml.ScalarEvent):
            top = self.frames[-1] if self.frames else None
            if top is not None and top[0] == "map" and top[2]:
                top[1], top[2] = event.value, False
            else:
                self._value_done()

    def _value_done(self) -> None:
        if self.frames:
            top = self.frames[-1]
            if top[0] == "map":
                top[2] = True
            else:
                top[1] += 1


def _refuse_anchors_tags_and_depth(text: str, file: str, fields: _FieldTracker) -> None:
    # At the event level, before any node graph exists: an alias bomb or a very deep
    # nesting is refused at once, and the recursive composer never sees it.
    depth = 0
    for event in yaml.parse(text, Loader=_Loader):
        fields.feed(event)
        mark = event.start_mark
        where = {"file": file, "line": mark.line + 1, "col": mark.column + 1}
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                raise SpecError(f"nested deeper than {MAX_DEPTH} levels", **where)
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1
        if isinstance(event, yaml.AliasEvent):
            raise SpecError(f"YAML alias '*{event.anchor}' is not allowed in a spec; "
                            "write the value out", **where)
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            raise SpecError(f"YAML anchor '&{anchor}' is not allowed in a spec; "
                            "write the value out", **where)
        tag = getattr(event, "tag", None)
        if tag is not None:  # untagged nodes carry None; every explicit tag is refused
            raise SpecError(f"YAML tag '{tag}' is not allowed in a spec", **where)


class _Converter:
    def __init__(self, file: str, marks: Marks) -> None:
        self.file = file
        self.marks = marks

    def error(self, node: yaml.Node, message: str, path: Path) -> SpecError:
        return SpecError(message, file=self.file, line=node.start_mark.line + 1,
                         col=node.start_mark.column + 1, field=format_path(path))

    def convert(self, node: yaml.Node, path: Path, depth: int) -> Any:
        if depth > MAX_DEPTH:
            raise self.error(node, f"nested deeper than {MAX_DEPTH} levels", path)
        self.marks.setdefault(path, (node.start_mark.line + 1, node.start_mark.column + 1))
        if isinstance(node, yaml.MappingNode):
            return self.mapping(node, path, depth)
        if isinstance(node, yaml.SequenceNode):
            return [self.convert(item, (*path, i), depth + 1) for i, item in enumerate(node.value)]
        return self.scalar(node, path)

    def mapping(self, node: yaml.MappingNode, path: Path, depth: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        first: dict[str, yaml.Node] = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                raise self.error(key_node, "YAML merge keys ('<<') are not allowed in a spec",
                                 path)
            if not isinstance(key_node, yaml.ScalarNode):
                raise self.error(key_node, "mapping keys must be plain names", path)
            key = self.scalar(key_node, path)
            if key is None:
                raise self.error(key_node, "a mapping key is empty (null); write a name", path)
            if not isinstance(key, str):
                key = str(key_node.value)  # the text as written: 1.50 stays "1.50"
            if key in first:
                line = first[key].start_mark.line + 1
                raise self.error(key_node, f"duplicate key '{key}' (first given on line {line})",
                                 (*path, key))
            first[key] = key_node
            self.marks[(*path, key)] = (key_node.start_mark.line + 1,
                                        key_node.start_mark.column + 1)
            out[key] = self.convert(value_node, (*path, key), depth + 1)
        return out

    def scalar(self, node: yaml.Node, path: Path) -> Any:
        value = node.value
        if node.style in ("'", '"', "|", ">"):  # quoted or block: text (libyaml: plain is '')
            return value
        if node.tag not in (_STR_TAG,) and node.tag.startswith("tag:yaml.org,2002:"):
            kind = node.tag.rsplit(":", 1)[1]
        else:
            kind = "str"
        if kind == "null":
            return None
        if kind == "bool":
            if value in _YAML11_BOOL:
                raise self.error(
                    node, f"'{value}' is ambiguous (YAML 1.1 reads it as a boolean); write "
                    f"true or false, or quote it if you meant the text", path)
            return value.lower() == "true"
        if kind == "str" and value[:1] not in _NUMBER_START:
            return value  # the common case: a name or an expression
        if kind == "timestamp" or _DATE.match(value):
            raise self.error(node, f"'{value}' is read as a date by YAML 1.1; quote it if it "
                             "is text", path)
        if _SEXAGESIMAL.match(value):
            raise self.error(
                node, f"'{value}' is ambiguous (YAML 1.1 reads it as a base-60 number); quote "
                "it if it is text, or write the number", path)
        if _LEADING_ZERO.match(value):
            raise self.error(
                node, f"'{value}' is ambiguous (YAML 1.1 reads a leading 0 as octal); write "
                "the number without leading zeros, or quote it", path)
        if _INT.match(value) or _HEX.match(value):
            digits = len(value.lstrip("+-"))
            if digits > MAX_INT_DIGITS:
                raise self.error(node, f"an integer of {digits} digits is longer than the limit "
                                 f"of {MAX_INT_DIGITS}; write large numbers as 1.5e60", path)
            return int(value, 16 if _HEX.match(value) else 10)
        if _FLOAT.match(value):
            number = float(value)
            if not math.isfinite(number):
                raise self.error(node, f"'{value}' overflows to infinity; numbers must be finite",
                                 path)
            if number == 0.0 and _NONZERO_MANTISSA.match(value):
                raise self.error(node, f"'{value}' underflows to 0; write 0 if you mean zero",
                                 path)
            return number
        if _SPECIAL_FLOAT.match(value):
            raise self.error(node, f"'{value}' is not a finite number", path)
        if kind in ("int", "float") or _YAML12_OCTAL.match(value):
            # YAML 1.1 reads 1_000 and 0b101 as numbers, YAML 1.2 reads 0o17 as one and 1.1
            # as text: refuse rather than guess which was meant.
            raise self.error(
                node, f"'{value}' is ambiguous (YAML versions read it as different numbers or "
                "as text); write a plain decimal number such as 1000 or 2.5e-3, or quote it "
                "if it is text", path)
        return value


def format_path(path: Path) -> str:
    """``('plant', 'P', 'den', 2)`` -> ``plant.P.den[2]``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text
