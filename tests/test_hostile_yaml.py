"""YAML structure and YAML 1.1 ambiguities: refused before schema validation, located,
fast and small; or read as the number the user meant."""

from __future__ import annotations

import json
import os
import tracemalloc
from pathlib import Path

import pytest
import yaml

from nlverify.errors import SpecError
from nlverify.spec import yamlsafe
from nlverify.spec.load import load_spec_text
from tests.conftest import example11_spec
from tests.hang import no_hang

BAD = Path(__file__).resolve().parent / "golden" / "bad"
# Example 11, kept here (not read from specs/) so that line numbers in these tests are fixed.
VALID = example11_spec("example11", header=(
    'title: "Undoing F = (.)^2 with C_P = 1"\nsource: "Appendix B, Example 11"\n'
    "description: >\n  The plant y' = y^2 + u is L(I, 1/s, (.)^2); the undo design with "
    "C_P = 1.\n"))


def _reject(run_cli, path: Path) -> dict:
    code, out, err = run_cli("validate", str(path), "--json")
    assert code == 2, (path.name, out, err)
    return json.loads(out)


@pytest.mark.parametrize(("name", "line", "col", "field", "words"), [
    ("02-anchor.yaml", 10, 8, "", "anchor '&t'"),
    ("03-alias-bomb.yaml", 2, 4, "", "anchor '&a'"),
    ("04-python-tag.yaml", 10, 8, "", "python/object/apply:os.system"),
    ("05-custom-tag.yaml", 10, 8, "", "tag '!secret'"),
    ("06-str-tag.yaml", 10, 8, "", "tag 'tag:yaml.org,2002:str'"),
    ("07-merge-key.yaml", 13, 5, "disturbances.u2", "merge keys"),
    ("08-duplicate-key.yaml", 10, 1, "controller", "first given on line 8"),
    ("09-duplicate-nested.yaml", 6, 20, "plant.outputs.y", "first given on line 6"),
    ("10-two-documents.yaml", 11, 1, "", "2 YAML documents"),
    ("11-empty.yaml", 1, None, "", "empty"),
    ("12-comments-only.yaml", 1, None, "", "empty"),
    ("13-top-level-list.yaml", 1, 1, "", "not a list"),
    ("14-top-level-scalar.yaml", 1, 1, "", "not a single value"),
    ("15-too-deep.yaml", 10, 47, "", "deeper than 40"),
    ("16-not-utf8.yaml", 10, 11, "", "not valid UTF-8"),
    ("17-nul-byte.yaml", 10, 9, "", "NUL byte"),
    ("18-control-char.yaml", 10, 12, "", "U+0007"),
])
def test_structure_refusals_name_the_place(run_cli, name: str, line: int, col: int | None,
                                           field: str, words: str) -> None:
    data = _reject(run_cli, BAD / name)
    assert (data["line"], data["col"], data["field"]) == (line, col, field)
    assert words in data["message"]


def test_alias_bomb_is_refused_at_once_and_small() -> None:
    data = (BAD / "03-alias-bomb.yaml").read_bytes()
    # PyYAML itself would build 9**9 ≈ 3.9e8 list items from this text.
    tracemalloc.start()
    with no_hang("the alias bomb"), pytest.raises(SpecError, match="anchor"):
        load_spec_text(data, "bomb.yaml")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 50e6


@pytest.mark.parametrize("depth", [41, 10_000])
def test_deep_nesting_is_refused_on_the_event_stream(depth: int) -> None:
    # Flow and block nesting alike; 10 000 levels would overflow the recursive composer.
    flow = "nlverify: 1\na: " + "[" * depth + "]" * depth + "\n"
    block = "nlverify: 1\n" + "".join(" " * i + f"k{i}:\n" for i in range(depth - 1)) + \
        " " * (depth - 1) + "k: 1\n"
    for text in (flow, block[: yamlsafe.MAX_BYTES - 1]):
        with no_hang(f"{depth} levels"), pytest.raises(SpecError, match="deeper than 40"):
            yamlsafe.load_yaml(text, "deep.yaml")


def test_nesting_at_the_limit_is_accepted() -> None:
    data, _ = yamlsafe.load_yaml("a: " + "[" * 39 + "1" + "]" * 39 + "\n", "ok.yaml")
    node = data["a"]
    for _ in range(38):
        node = node[0]
    assert node == [1]


def test_file_size_cap(run_cli, tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    big.write_text(VALID + "# " + "x" * yamlsafe.MAX_BYTES + "\n")
    data = _reject(run_cli, big)
    assert "larger than the limit" in data["message"]
    # Just under the cap, a worst case of many small numbers is still read.
    numbers = "nlverify: 1\nname: n\nparameters: {" + ", ".join(
        f"p{i}: {i}.5" for i in range(10_000)) + "}\n"
    numbers = numbers[: numbers.rindex(",", 0, yamlsafe.MAX_BYTES - 2)] + "}\n"
    with no_hang("10 000 numbers"):
        tree, _ = yamlsafe.load_yaml(numbers, "numbers.yaml")
    assert len(tree["parameters"]) > 2000


def test_a_huge_file_is_refused_without_being_read(run_cli, tmp_path: Path) -> None:
    huge = tmp_path / "huge.yaml"
    with huge.open("wb") as fh:  # sparse: 4 GiB on paper, nothing on disk
        fh.truncate(4 << 30)
    tracemalloc.start()
    with no_hang("a 4 GiB file"):
        data = _reject(run_cli, huge)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert "larger than the limit" in data["message"]
    assert peak < 10e6


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_pipes_and_devices_are_refused_before_they_are_opened(run_cli, tmp_path: Path,
                                                              kind: str) -> None:
    path = Path("/dev/zero")  # never ends
    if kind == "fifo":
        path = tmp_path / "pipe.yaml"
        os.mkfifo(path)  # opening it for reading would block forever
    data = _reject(run_cli, path)
    assert data["file"] == str(path) and "not a regular file" in data["message"]


def test_utf8_bom_is_accepted(run_cli, tmp_path: Path) -> None:
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + VALID.encode())
    code, _, err = run_cli("validate", str(path))
    assert code == 0, err


def test_null_key_is_refused() -> None:
    with pytest.raises(SpecError, match="key is empty"):
        yamlsafe.load_yaml("~: 1\n", "k.yaml")


# ---------------------------------------------------------------- YAML 1.1 ambiguities

def _bound(text: str) -> str:
    return VALID.replace("u2: {bound: 1.0}", f"u2: {{bound: {text}}}")


@pytest.mark.parametrize(("text", "value"), [
    ("1.5e3", 1500.0), ("1e3", 1000.0), ("2.5E-3", 0.0025), (".5", 0.5), ("+1.0", 1.0),
    ("7", 7.0), ("0x1F", 31.0),
])
def test_numbers_pyyaml_leaves_as_text_are_read_as_meant(run_cli, tmp_path: Path, text: str,
                                                         value: float) -> None:
    path = tmp_path / "n.yaml"
    path.write_text(_bound(text))
    code, _, err = run_cli("validate", str(path))
    assert code == 0, err
    assert load_spec_text(path.read_bytes()).spec.disturbances["u2"].bound == value


def test_pyyaml_really_is_ambiguous_here() -> None:
    # Why the loader does its own scalar reading: YAML 1.1 (PyYAML) coerces these silently.
    assert yaml.safe_load("a: 1.5e3")["a"] == "1.5e3"
    assert yaml.safe_load("a: 1e400")["a"] == "1e400"
    assert yaml.safe_load("a: 12:30")["a"] == 750
    assert yaml.safe_load("a: NO")["a"] is False
    assert yaml.safe_load("a: 010")["a"] == 8
    assert str(yaml.safe_load("a: 2024-05-01")["a"]) == "2024-05-01"


@pytest.mark.parametrize(("text", "words"), [
    ("1e400", "overflows to infinity"),
    ("1e-400", "underflows to 0"),
    ("12:30", "base-60"),
    ("NO", "boolean"),
    ("yes", "boolean"),
    ("Off", "boolean"),
    ("2024-05-01", "date"),
    ("010", "octal"),
    ("0o10", "ambiguous"),
    ("1_000", "ambiguous"),
    ("0b101", "ambiguous"),
    (".nan", "not a finite number"),
    (".inf", "not a finite number"),
])
def test_ambiguous_scalars_are_refused_with_the_reason(run_cli, tmp_path: Path, text: str,
                                                       words: str) -> None:
    path = tmp_path / "a.yaml"
    path.write_text(_bound(text))
    data = _reject(run_cli, path)
    assert data["field"] == "disturbances.u2.bound" and data["line"] == 18
    assert words in data["message"]


def test_quoted_values_stay_text(run_cli, tmp_path: Path) -> None:
    # Quoting is the documented way out: a quoted 'NO' is text, so a number field refuses it
    # as text (not as the boolean false), and a title may be a quoted date.
    path = tmp_path / "q.yaml"
    path.write_text(_bound("'NO'"))
    assert "the text 'NO'" in _reject(run_cli, path)["message"]
    path.write_text(VALID.replace('title: "', 'title: "2024-05-01 '))
    code, _, err = run_cli("validate", str(path))
    assert code == 0, err
