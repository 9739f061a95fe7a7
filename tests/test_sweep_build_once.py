"""A montecarlo sweep over a parameter builds the model once (its template, every
parameter symbolic) and substitutes each grid value: the same System, and so the same
results bit for bit, as building the spec with ``--set`` at that value from scratch.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import sympy as sp

from nlverify import units
from nlverify.model.build import build_template, instantiate
from nlverify.spec.load import load_spec_text
from tests.conftest import Cli

# x' = -a x + x^3/4 + u + u1 with u = -y_hat/2: the parameter enters the dynamics, the
# measured signal and the reference.
SPEC = """nlverify: 1
name: sweep-once
parameters: {a: 1.0}
plant:
  states: {x: 0.2}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-a*x + x**3/4 + u"}
controller: {map: "-y/2 + a*r/10"}
reference: {expr: "a*sin(t)/4"}
disturbances: {u1: {bound: 0.3}, u2: {bound: 0.1}}
checks:
  montecarlo:
    samples: 6
    horizon: 2
    families: [constant, noise]
    adversarial: false
SWEEP"""
VALUES = [1.0, 0.5, 0.25, 0.125]


def _results(out: str) -> dict[str, dict[str, Any]]:
    return {c["target"]: c for c in json.loads(out)["checks"]}


def test_a_template_instantiated_is_the_system_built_with_the_value() -> None:
    loaded = load_spec_text(SPEC.replace("SWEEP", ""), "once.yaml")
    template = build_template(loaded)
    a = template.symbols["a"]
    assert any(e.has(a) for e in template.system.loop.rhs)
    for value in VALUES:
        point = instantiate(template, {"a": value})
        fresh = instantiate(build_template(loaded), {"a": value})
        assert point.loop.rhs == fresh.loop.rhs and point.loop.signals == fresh.loop.signals
        assert point.parameters == {"a": value}
        exact = {a: sp.Rational(value)}  # the double's exact rational, as building gives
        assert point.loop.rhs == tuple(e.xreplace(exact) for e in template.system.loop.rhs)
        assert not any(e.has(a) for e in point.loop.rhs)


def test_the_sweep_builds_once_and_equals_a_check_per_value_built_from_scratch(
        run_cli: Cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    built: list[str] = []
    original = units.build_template

    def counting(loaded: Any) -> Any:
        built.append(loaded.spec.name)
        return original(loaded)

    monkeypatch.setattr(units, "build_template", counting)
    monkeypatch.setattr(units, "_TEMPLATES", {})
    monkeypatch.setattr(units, "_SYSTEMS", {})
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(SPEC.replace("SWEEP", f"    sweep: {{parameter: a, values: {VALUES}}}\n"))
    db = str(tmp_path / "runs.db")
    code, out, err = run_cli("check", str(sweep), "--json", "--db", db)
    assert code in (0, 1), err
    assert built == ["sweep-once"]  # one build for the spec and its four grid values
    swept = _results(out)
    assert len(swept) == len(VALUES) + 1
    point = tmp_path / "point.yaml"
    point.write_text(SPEC.replace("SWEEP", ""))
    for value in VALUES:
        monkeypatch.setattr(units, "_TEMPLATES", {})  # rebuilt from the spec text
        monkeypatch.setattr(units, "_SYSTEMS", {})
        code, out, err = run_cli("check", str(point), "--set", f"a={value}", "--json",
                                 "--db", db)
        assert code in (0, 1), err
        (alone,) = _results(out).values()
        here = swept[f"a={value:g}"]
        assert here["verdict"] == alone["verdict"]
        assert {k: v for k, v in here["metrics"].items() if k != "a"} == alone["metrics"]
    assert built.count("sweep-once") == 1 + len(VALUES)
