"""The registries are the single source: the schema, the option models, the CLI help and
specs/README.md all follow what the checks, families, engines, controller forms and
functions declare."""

from __future__ import annotations

import json
import re
import typing
from typing import Any

import pytest
from pydantic import BaseModel

from nlverify.checks.registry import load_all
from nlverify.expr.functions import KNOWN_FUNCTIONS
from nlverify.falsify.options import MonteCarloOptions
from nlverify.sim.registry import CAMPAIGN_FAMILIES, ENGINES, FAMILIES
from nlverify.spec.models import CONTROLLER_FORMS, SAMPLING_METHODS
from tests.conftest import ROOT, SPECS

README = (SPECS / "README.md").read_text(encoding="utf-8")


def _text(value: Any) -> str:
    """A default as specs/README.md writes it."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_text(v) for v in value) + "]"
    return str(value)


def _submodel(annotation: Any) -> type[BaseModel] | None:
    for arg in (annotation, *typing.get_args(annotation)):
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            return arg
    return None


def model_options(model: type[BaseModel], prefix: str = "") -> dict[str, str]:
    """Every option of a model, nested ones as ``parent.child``, with its default."""
    found: dict[str, str] = {}
    for name, field in model.model_fields.items():
        if field.is_required():
            found[prefix + name] = "required"
        else:
            found[prefix + name] = f"`{_text(field.get_default(call_default_factory=True))}`"
        sub = _submodel(field.annotation)
        if sub is not None:
            found.update(model_options(sub, f"{prefix}{name}."))
    return found


def readme_options(check: str) -> dict[str, str]:
    """The option table under '#### `CHECK` options' in specs/README.md."""
    match = re.search(rf"^#### `{re.escape(check)}` options\n(.*?)(?=^#|\Z)", README,
                      re.S | re.M)
    assert match, f"specs/README.md has no section '#### `{check}` options'"
    rows = re.findall(r"^\| `([\w.]+)` \| ([^|]+?) \|", match.group(1), re.M)
    return dict(rows)


@pytest.mark.parametrize("check", list(load_all()))
def test_readme_documents_every_option_with_its_default(check: str) -> None:
    declared = model_options(load_all()[check].Options)
    documented = readme_options(check)
    assert sorted(documented) == sorted(declared), check
    for name, default in declared.items():
        assert documented[name] == default, (check, name)


def test_the_option_reader_sees_nested_and_required_options() -> None:
    options = model_options(MonteCarloOptions)
    assert options["samples"] == "`200`"
    assert options["sweep.parameter"] == "required"
    assert options["bisect.tolerance"] == "`0.005`"
    assert options["families"] == "`[" + ", ".join(CAMPAIGN_FAMILIES) + "]`"


def test_readme_lists_every_family_engine_form_method_and_function() -> None:
    for name, family in FAMILIES.items():
        row = re.search(rf"^\| `{name}` \| ([^|]*) \|", README, re.M)
        assert row, name
        written = dict(re.findall(r"`(\w+)=([^`]+)`", row.group(1)))
        assert written == {k: f"{v:g}" for k, v in family.options.items()}, name
    for engine in ENGINES:
        assert f"`{engine}`" in README, engine
    for form in CONTROLLER_FORMS:
        assert f"`{form}`" in README, form
    for method in SAMPLING_METHODS:
        assert f"`{method}`" in README, method
    functions = re.search(r"^- `([a-z ]+)`", README, re.M)
    assert functions and set(functions.group(1).split()) == set(KNOWN_FUNCTIONS)


def test_option_literals_come_from_the_registry() -> None:
    schema = MonteCarloOptions.model_json_schema()
    assert schema["properties"]["families"]["items"]["enum"] == list(FAMILIES)
    assert schema["properties"]["engine"]["enum"] == list(ENGINES)
    assert MonteCarloOptions().families == list(CAMPAIGN_FAMILIES)
    with pytest.raises(ValueError, match="families"):
        MonteCarloOptions(families=["brownian"])  # type: ignore[list-item]


def test_cli_help_lists_the_registered_families_and_engines(run_cli: Any) -> None:
    code, out, _ = run_cli("simulate", "--help")
    assert code == 0
    flat = " ".join(out.split())
    for name, family in FAMILIES.items():
        assert name in flat, name
        for option, value in family.options.items():
            assert f"{option}={value:g}" in flat, (name, option)
    assert "[" + "|".join(ENGINES) + "]" in flat


def _schema(run_cli: Any) -> dict[str, Any]:
    code, out, err = run_cli("schema")
    assert code == 0, err
    data: dict[str, Any] = json.loads(out)
    return data


def _resolve(schema: dict[str, Any], node: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        node = schema["$defs"][node["$ref"].rsplit("/", 1)[-1]]
    return node


def test_schema_describes_every_checks_options(run_cli: Any) -> None:
    schema = _schema(run_cli)
    listed, mapped = schema["properties"]["checks"]["anyOf"]
    checks = load_all()
    assert listed["items"]["enum"] == list(checks)
    assert mapped["additionalProperties"] is False
    assert set(mapped["properties"]) == set(checks)
    for name, check in checks.items():
        ref, null = mapped["properties"][name]["anyOf"]
        assert null == {"type": "null"}
        options = _resolve(schema, ref)
        assert options["additionalProperties"] is False, name
        assert set(options["properties"]) == set(check.Options.model_fields), name


def test_schema_refuses_what_the_checks_refuse(run_cli: Any) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    from nlverify.spec.yamlsafe import load_yaml

    validator = jsonschema.Draft202012Validator(_schema(run_cli))
    data, _ = load_yaml((SPECS / "example11.yaml").read_bytes(), "example11.yaml")
    data["checks"] = {"montecarlo": {"samples": 50, "families": ["constant"]}}
    data["expect"] = {"montecarlo": "falsified"}
    assert not list(validator.iter_errors(data))
    for bad in ({"montecarlo": {"sampels": 50}}, {"montecarlo": {"families": ["brownian"]}},
                {"montecarlo": {"engine": "rk45"}}, {"no_such_check": None}, ["no_such_check"],
                {"incremental": {"samples": 4}}):
        data["checks"] = bad
        assert list(validator.iter_errors(data)), bad
    data["checks"] = ["montecarlo"]
    data["expect"] = {"montecarlo:loop": "falsified"}
    assert not list(validator.iter_errors(data))
    data["expect"] = {"no_such_check": "proved"}
    assert list(validator.iter_errors(data))


def test_schema_and_option_models_agree_on_a_misspelled_option(run_cli: Any,
                                                                tmp_path: Any) -> None:
    # what the schema refuses, the tool refuses too, with the field named
    path = tmp_path / "bad.yaml"
    text = (SPECS / "example11.yaml").read_text(encoding="utf-8")
    text = re.sub(r"(?ms)^checks:.*?(?=^\S)", "checks:\n  montecarlo: {sampels: 5}\n", text)
    path.write_text(re.sub(r"(?ms)^expect:.*?(?=^\S|\Z)", "", text), encoding="utf-8")
    code, _, err = run_cli("validate", str(path))
    assert code == 2
    assert "checks.montecarlo" in err and "sampels" in err


def test_the_certificate_registry_is_the_one_list() -> None:
    """The option type, the CLI choice, the check's order and the docs table all come from
    nlverify.certify.registry.CERTIFICATES."""
    import typing

    import click

    from nlverify.certify.options import LyapunovOptions
    from nlverify.certify.registry import CERTIFICATES
    from nlverify.cli import cli

    names = list(CERTIFICATES)
    item = LyapunovOptions.model_fields["certificates"].annotation
    assert list(typing.get_args(typing.get_args(typing.get_args(item)[0])[0])) == names
    option = next(p for p in cli.commands["certify"].params if p.name == "certificates")
    assert isinstance(option.type, click.Choice) and list(option.type.choices) == names
    page = (ROOT / "docs" / "certificates.md").read_text(encoding="utf-8")
    for kind in CERTIFICATES.values():
        assert f"| `{kind.name}` | {kind.proves} |" in page, kind.name
