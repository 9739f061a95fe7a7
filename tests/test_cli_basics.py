"""CLI basics: help on every command, the catalog validates and lists, the JSON Schema
describes every catalog spec, and `check --json` prints the documented object."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import pytest

from nlverify.cli import cli
from tests.conftest import ROOT, SPECS

CATALOG = {
    "example11", "example14", "example15", "sec233-nonlinear-damping",
    "example2-observer-cubic", "example1-nmp", "appendixA-state-x", "appendixA-observer-x",
    "appendixA-observer-xi", "appendixA-model-follower", "appendixC-discrete-model-follower",
    "sec241-lambda", "sec241-lambda-inconsistent",
    "appendixA-adaptive-rational", "appendixA-adaptive-tanh",
    "appendixC-testbed", "appendixC-testbed-400hz",
}
SPEC_FILES = sorted(SPECS.glob("*.yaml"))


def test_the_catalog_has_exactly_the_design_rows() -> None:
    assert {p.stem for p in SPEC_FILES} == CATALOG


@pytest.mark.parametrize("name", sorted(cli.commands))
def test_every_command_has_help_with_an_example(run_cli, name: str) -> None:
    command = cli.commands[name]
    assert command.help and command.help.strip().splitlines()[0], name
    code, out, err = run_cli(name, "--help")
    assert code == 0, err
    assert f"Usage: nlverify {name}" in out
    assert "Example:" in out, f"{name} --help has no Example block"


def test_top_level_help_lists_every_command(run_cli) -> None:
    code, out, _ = run_cli("--help")
    assert code == 0
    for name in cli.commands:
        assert name in out


def test_validate_accepts_the_whole_catalog(run_cli) -> None:
    code, out, err = run_cli("validate", *map(str, SPEC_FILES), "--json")
    assert code == 0, err
    valid = json.loads(out)["valid"]
    assert {v["name"] for v in valid} == CATALOG
    assert all(len(v["hash"]) == 64 for v in valid)
    code, out, _ = run_cli("validate", *map(str, SPEC_FILES))
    assert code == 0 and out.count("ok ") == len(CATALOG)


def test_specs_lists_the_catalog_with_titles_and_sources(run_cli) -> None:
    code, out, _ = run_cli("specs", "--json")
    assert code == 0
    entries = json.loads(out)
    assert {e["name"] for e in entries} == CATALOG
    for e in entries:
        assert e["title"] and e["source"], e
        assert (ROOT / e["file"]).is_file()
    code, out, _ = run_cli("specs")
    assert code == 0
    for e in entries:
        assert e["file"] in out
        assert e["title"][:30] in " ".join(out.split()), e["title"]


def test_every_spec_names_its_design_verdicts() -> None:
    # Until every check named there is registered, the docs/catalog.md verdicts are a comment.
    for path in SPEC_FILES:
        text = path.read_text(encoding="utf-8")
        assert "expected (docs/catalog.md)" in text or "expect:" in text, path.name
        assert "\ndescription:" in text, path.name


def _schema(run_cli) -> dict:
    code, out, _ = run_cli("schema")
    assert code == 0
    return json.loads(out)


def test_schema_is_json_schema_of_the_format(run_cli) -> None:
    schema = _schema(run_cli)
    assert schema["$schema"].startswith("https://json-schema.org/")
    assert schema["type"] == "object"
    props = schema["properties"]
    for key in ("nlverify", "name", "title", "source", "description", "parameters", "plant",
                "controller", "disturbances", "reference", "checks", "expect", "seed"):
        assert key in props, key
    assert set(schema["required"]) >= {"nlverify", "name", "plant", "controller"}
    assert schema.get("additionalProperties") is False
    defs = schema["$defs"]
    for name in ("LPlant", "ODEPlant", "Controller", "Sampling", "Disturbance", "Undo",
                 "ModelFollower", "Observer", "StateFeedback", "LTI"):
        assert name in defs, name
        assert defs[name].get("additionalProperties") is False, name


def test_schema_validates_every_catalog_spec_and_refuses_a_bad_one(run_cli) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    from nlverify.spec.yamlsafe import load_yaml

    schema = _schema(run_cli)
    validator = jsonschema.Draft202012Validator(schema)
    validator.check_schema(schema)
    for path in SPEC_FILES:
        data, _ = load_yaml(path.read_bytes(), str(path))
        errors = list(validator.iter_errors(data))
        assert not errors, (path.name, [e.message for e in errors[:3]])
    data, _ = load_yaml((SPECS / "example11.yaml").read_bytes(), "example11.yaml")
    data["titel"] = data.pop("title")
    assert list(validator.iter_errors(data))


def test_check_json_prints_the_documented_object(run_cli, db_path: Path) -> None:
    code, out, _ = run_cli("check", str(SPECS / "example14.yaml"), "--json", "--only",
                           "structure")
    assert code == 0
    data = json.loads(out)
    assert set(data) >= {"run_id", "spec", "verdict", "checks"}
    assert data["spec"]["name"] == "example14" and len(data["spec"]["hash"]) == 64
    assert data["verdict"] == "passed"
    assert data["checks"]
    for item in data["checks"]:
        assert set(item) >= {"check", "target", "verdict", "summary", "metrics"}
        assert item["verdict"] in {"proved", "falsified", "no_counterexample", "inconclusive"}
        assert all(isinstance(v, int | float) and math.isfinite(v)
                   for v in item["metrics"].values()), item["metrics"]
    with sqlite3.connect(db_path) as conn:
        assert conn.execute("select id from runs").fetchall() == [(data["run_id"],)]


@pytest.mark.parametrize("path", SPEC_FILES, ids=[p.stem for p in SPEC_FILES])
def test_structure_check_passes_on_every_catalog_spec(run_cli, path: Path) -> None:
    code, out, err = run_cli("check", str(path), "--only", "structure", "--json",
                             "--no-store")
    assert code == 0, (out, err)
    checks = json.loads(out)["checks"]
    assert checks[0]["target"] == "loop" and checks[0]["verdict"] == "proved"


def test_set_selects_the_example1_design_and_refuses_unknown_parameters(run_cli) -> None:
    spec = str(SPECS / "example1-nmp.yaml")
    code, _, _ = run_cli("check", spec, "--only", "structure", "--no-store",
                         "--set", "augmented=1")
    assert code == 0
    code, _, err = run_cli("check", spec, "--only", "structure", "--no-store",
                           "--set", "augmentd=1")
    assert code == 2 and "augmentd" in err and err.count("\n") == 1


def test_the_readme_example_is_a_valid_spec(run_cli, tmp_path: Path) -> None:
    import re

    from tests.conftest import ROOT

    block = re.search(r"```yaml\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert block is not None
    spec = tmp_path / "readme.yaml"
    spec.write_text(block.group(1))
    code, out, err = run_cli("validate", str(spec))
    assert code == 0 and "ok" in out, err
