"""The error format, pinned: every file of the rejection corpus gives one line
``FILE:LINE:COL: field.path: message (hint)`` on stderr, exit 2, and under ``--json`` one
JSON object with those fields. The expected output lives in tests/golden/; regenerate it
with ``NLVERIFY_UPDATE_GOLDEN=1 python -m pytest tests/test_hostile_format.py`` and
review the diff.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from tests.hang import no_hang

GOLDEN = Path(__file__).resolve().parent / "golden"
CORPUS = sorted((GOLDEN / "bad").glob("*.yaml"))
UPDATE = bool(os.environ.get("NLVERIFY_UPDATE_GOLDEN"))
LOCATED = re.compile(r"error: (?P<file>[^:]+\.yaml):(?P<line>\d+)(:(?P<col>\d+))?: ")


def _outputs(run_cli, monkeypatch: pytest.MonkeyPatch) -> tuple[list[str], list[str]]:
    # Bare file names, so that the golden text does not depend on the checkout's location.
    monkeypatch.chdir(GOLDEN / "bad")
    lines, objects = [], []
    run_cli("validate", CORPUS[-1].name)  # warm: the first call imports the model stack
    for path in CORPUS:
        with no_hang(path.name):  # in process, imports done: typically a few ms
            code, out, err = run_cli("validate", path.name)
        assert code == 2, (path.name, code, out, err)
        assert out == "", path.name
        assert err.endswith("\n") and err.count("\n") == 1, (path.name, err)
        lines.append(err.rstrip("\n"))
        code, out, err = run_cli("validate", path.name, "--json")
        assert code == 2, path.name
        objects.append(json.dumps(json.loads(out), sort_keys=True))
    return lines, objects


def _compare(name: str, actual: list[str]) -> None:
    path = GOLDEN / name
    text = "\n".join(actual) + "\n"
    if UPDATE:
        path.write_text(text, encoding="utf-8")
    assert path.read_text(encoding="utf-8") == text, f"{name} changed; see the module docstring"


def test_corpus_is_large_enough() -> None:
    assert len(CORPUS) >= 70


def test_every_rejection_is_one_located_line_and_one_json_object(
        run_cli, monkeypatch: pytest.MonkeyPatch, db_path: Path) -> None:
    lines, objects = _outputs(run_cli, monkeypatch)
    for path, line, raw in zip(CORPUS, lines, objects, strict=True):
        match = LOCATED.match(line)
        assert match, line
        assert match["file"] == path.name
        data = json.loads(raw)
        assert set(data) == {"error", "file", "line", "col", "field", "message", "hint", "text",
                             "exit_code"}
        assert data["error"] == "SpecError" and data["exit_code"] == 2
        assert data["file"] == path.name and data["line"] == int(match["line"])
        assert data["col"] == (int(match["col"]) if match["col"] else None)
        # The one-line text is exactly the JSON's fields joined in the documented order.
        head = f"{data['file']}:{data['line']}" + (f":{data['col']}" if data["col"] else "")
        expected = head + ": " + (f"{data['field']}: " if data["field"] else "") + \
            data["message"] + (f" ({data['hint']})" if data["hint"] else "")
        assert data["text"] == expected
        assert line == f"error: {expected}"
    assert not db_path.exists()  # validate writes nothing
    _compare("errors.txt", lines)
    _compare("errors.jsonl", objects)


def test_hint_names_the_close_field(run_cli, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(GOLDEN / "bad")
    code, out, _ = run_cli("validate", "32-unknown-field-hint.yaml", "--json")
    data = json.loads(out)
    assert code == 2
    assert (data["line"], data["col"], data["field"]) == (10, 3, "controller.samplng")
    assert data["hint"] == "did you mean 'sampling'?"


def test_usage_errors_are_one_line_and_json(run_cli, tmp_path: Path) -> None:
    code, _, err = run_cli("check", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and "is a directory" in err
    code, out, _ = run_cli("check", str(tmp_path), "--json")
    data = json.loads(out)
    assert code == 2 and data["error"] == "UsageError" and "is a directory" in data["message"]
    code, _, err = run_cli("check", "--no-such-flag", "x.yaml")
    assert code == 2 and err.count("\n") == 1 and "--no-such-flag" in err and "--help" in err


def test_spec_text_is_never_rich_markup(run_cli, tmp_path: Path) -> None:
    # A title (or any spec text) with '[/red]' used to crash the verdict table (exit 4).
    spec = tmp_path / "markup.yaml"
    spec.write_text((GOLDEN / "bad" / "02-anchor.yaml").read_text().replace(
        "title: &t hello", 'title: "closing [/red] and [bold]bold[/bold]"'))
    code, out, err = run_cli("check", str(spec), "--no-store")
    assert code == 0, err
    assert "closing [/red] and [bold]bold[/bold]" in out


def test_spec_name_cannot_climb_directories(run_cli, tmp_path: Path) -> None:
    spec = tmp_path / "name.yaml"
    spec.write_text((GOLDEN / "bad" / "02-anchor.yaml").read_text().replace(
        "name: bad", "name: x..y").replace("title: &t hello\n", ""))
    code, _, err = run_cli("validate", str(spec))
    assert code == 2 and "name: 'x..y' contains '..'" in err
    spec.write_text(spec.read_text().replace("name: x..y", "name: .hidden"))
    code, _, err = run_cli("validate", str(spec))
    assert code == 2 and "name: '.hidden' is not of the allowed form" in err
