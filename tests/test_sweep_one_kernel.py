"""Sweeps on one kernel: a parameter given a value (``--set``, a sweep's point, a campaign
axis, a replayed run's overrides) is a runtime value of the simulation's compiled model,
so every value runs on one kernel, and the three paths agree bit for bit. The System
itself (what certificates, equilibria and the structure check read) still folds the
exact rational, and the runtime double is the one that rational rounds to.

Folded and runtime arithmetic differ where folding let sympy combine constants (a*a/8
becomes one rational): there they agree to round-off (1e-12 relative), not bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nlverify import units
from nlverify.model.build import build_template, instantiate
from nlverify.sim import kernel
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import draw
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.spec.load import load_spec_text
from tests.conftest import Cli

pytestmark = pytest.mark.usefixtures("kernel_cache")

# x' = -a x + a² x³/8 + b + u + u1 with u = -a y/2: a enters products that folding
# combines into single rationals, b a sum it cannot combine with anything.
SPEC = """nlverify: 1
name: one-kernel
parameters: {a: A, b: 0.25}
plant:
  states: {x: 0.2}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-a*x + a*a*x**3/8 + b + u"}
controller: {map: "-a*y/2"}
disturbances: {u1: {bound: 0.3}}
checks:
  structure:
  montecarlo:
    samples: 3
    horizon: 1
    families: [constant]
    adversarial: false
SWEEP"""
VALUES = [1.0, 1.3, 2.05]


def _spec(tmp_path: Path, name: str, a: float = 1.0, sweep: bool = False) -> str:
    text = SPEC.replace("A", repr(a)).replace(
        "SWEEP", f"    sweep: {{parameter: a, values: {VALUES}}}\n" if sweep else "")
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _results(out: str) -> dict[str, dict[str, Any]]:
    return {f"{c['check']}:{c['target']}": c for c in json.loads(out)["checks"]}


@pytest.fixture
def compiles(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, ...]]:
    """The parameters of every model the kernel compiles in the test (fresh caches)."""
    seen: list[tuple[str, ...]] = []
    original = kernel._compile

    def counting(model: Any, specialized: bool) -> Any:
        seen.append(tuple(s.name for s in model.p))
        return original(model, specialized)

    monkeypatch.setattr(kernel, "_compile", counting)
    monkeypatch.setattr(kernel, "_KERNELS", {})
    monkeypatch.setattr(units, "_TEMPLATES", {})
    monkeypatch.setattr(units, "_SYSTEMS", {})
    return seen


def test_a_sweep_compiles_once_and_check_set_and_replay_agree_bit_for_bit(
        run_cli: Cli, tmp_path: Path, compiles: list[tuple[str, ...]]) -> None:
    db = str(tmp_path / "runs.db")
    code, out, err = run_cli("check", _spec(tmp_path, "sweep.yaml", sweep=True),
                             "--only", "montecarlo", "--json", "--db", db)
    assert code in (0, 1), err
    assert compiles == [("a",)]  # one kernel for the three points, a a runtime value
    swept = _results(out)
    run_id = json.loads(out)["run_id"]
    point = _spec(tmp_path, "point.yaml")
    for value in VALUES[1:2]:
        code, out, err = run_cli("check", point, "--only", "montecarlo", "--set",
                                 f"a={value!r}", "--json", "--db", db)
        assert code in (0, 1), err
        alone = _results(out)["montecarlo:loop"]
        here = swept[f"montecarlo:a={value:g}"]
        assert here["verdict"] == alone["verdict"]
        # == on floats read back from JSON: bit for bit
        assert {k: v for k, v in here["metrics"].items() if k != "a"} == alone["metrics"]
    assert compiles == [("a",)]  # --set a runs on the sweep's kernel
    code, out, err = run_cli("replay", run_id, "--json", "--db", db)
    replay = json.loads(out)
    assert code == 0 and replay["exact"] is True, err
    assert len(replay["cases"]) >= len(VALUES)  # every point's stored cases
    # the value written into the file is folded: its own kernel, equal to round-off
    for value in VALUES[1:2]:
        code, out, err = run_cli("check", _spec(tmp_path, "folded.yaml", value),
                                 "--only", "montecarlo", "--json", "--db", db)
        assert code in (0, 1), err
        folded = _results(out)["montecarlo:loop"]
        here = swept[f"montecarlo:a={value:g}"]
        assert folded["verdict"] == here["verdict"]
        for key, number in folded["metrics"].items():
            assert math.isclose(here["metrics"][key], number, rel_tol=1e-12,
                                abs_tol=1e-15), key
    assert compiles == [("a",), ()]


def test_the_structure_check_reads_the_exact_value_whatever_the_path(
        run_cli: Cli, tmp_path: Path) -> None:
    value = 1.3
    code, set_out, err = run_cli("check", _spec(tmp_path, "point.yaml"), "--only",
                                 "structure", "--set", f"a={value!r}", "--json", "--no-store")
    assert code in (0, 1), err
    code, file_out, err = run_cli("check", _spec(tmp_path, "file.yaml", value), "--only",
                                  "structure", "--json", "--no-store")
    assert code in (0, 1), err
    by_set, by_file = _results(set_out), _results(file_out)
    assert by_set and by_set.keys() == by_file.keys()
    for key, result in by_file.items():
        assert by_set[key]["verdict"] == result["verdict"]
        assert by_set[key]["metrics"] == result["metrics"]  # exact, bit for bit


def _systems(values: dict[str, float], runtime: list[str]) -> Any:
    loaded = load_spec_text("""nlverify: 1
name: offset
parameters: {a: 0.0}
plant:
  states: {x: 0.5}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-x + a + u"}
controller: {map: "0"}
""", "offset.yaml")
    template = build_template(loaded)
    return (instantiate(template, values),
            instantiate(template, values, runtime=runtime))


def test_the_runtime_double_is_the_one_the_folded_rational_rounds_to() -> None:
    # x' = -x + a: the folded constant and the runtime value meet the same one addition,
    # so the trajectories are equal bit for bit exactly when the doubles are equal
    horizon = 0.05
    for value in (0.1, 1 / 3, 1.005, 2.5e-7, -123456.789, 2.0 ** -30):
        folded, runtime = _systems({"a": value}, ["a"])
        assert folded.loop.rhs == runtime.loop.rhs  # the System itself folds the value
        model = sim_model(runtime)
        assert [s.name for s in model.p] == ["a"] and model.p_nominal.tolist() == [value]
        assert sim_model(folded).p == ()
        zero = draw("zero", 1, np.zeros(len(model.w)), seed=0)
        settings = SimulationSettings(horizon=horizon)
        a = simulate_batch(folded, zero, settings, engine="numpy")
        b = simulate_batch(runtime, zero, settings, engine="numpy")
        assert np.array_equal(a.final_state, b.final_state), value
        assert np.array_equal(a.sup_state, b.sup_state), value
        # the closed form x(T) = a + (x0 - a) e^-T, to RK4's error at h = 1e-3
        exact = value + (0.5 - value) * math.exp(-horizon)
        assert a.final_state[0, 0] == pytest.approx(exact, rel=1e-12, abs=1e-15)


def test_every_value_shares_one_view_and_a_replaced_loop_is_simulated_as_it_is() -> None:
    _, first = _systems({"a": 0.1}, ["a"])
    _, second = _systems({"a": 0.2}, ["a"])
    assert sim_model(first).key() == sim_model(second).key()
    assert sim_model(second).p_nominal.tolist() == [0.2]
    folded, _ = _systems({"a": 0.3}, [])
    other = dataclasses.replace(first, loop=folded.loop)  # a loop the view does not stand for
    assert sim_model(other).p == ()


def test_a_campaign_axis_runs_every_point_on_one_kernel(
        run_cli: Cli, tmp_path: Path, compiles: list[tuple[str, ...]]) -> None:
    spec = _spec(tmp_path, "point.yaml")
    campaign = tmp_path / "axis.yaml"
    campaign.write_text(f"""nlverify: 1
campaign: axis
specs:
  - path: {spec}
    checks: [montecarlo]
    grid: {{axes: {{a: {VALUES}}}}}
    unexpected: report
""")
    code, out, err = run_cli("campaign", str(campaign), "--db", str(tmp_path / "c.db"),
                             "--executor", "serial", "--json")
    assert code in (0, 1), err
    assert json.loads(out)["summary"]["cases"] == len(VALUES)
    assert compiles == [("a",)]
