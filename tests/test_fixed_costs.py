"""The fixed costs around the kernel that a small check no longer pays, same results.

A SimModel's structural key prints every expression (sympy's str): it is printed once per
expression group, whatever the number of look-ups and of models ``dataclasses.replace``
derives, and a System's model is one object however often the engine asks (a Runtime
view's too, with that System's values). The escapes of one family among merged random
cases are re-run on that family's own compact signals, as the random stage ran them (not
on the union of every family's terms: 32 sines of noise for a constant bias), so with the
random stage's metrics. A run asked without domain exits (escape times, margins) skips
the replay of each escape and has the same metrics.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nlverify.falsify.cases import random_cases
from nlverify.model.build import build_system
from nlverify.sim import compiled_model
from nlverify.sim.compiled_model import sim_model
from nlverify.sim.disturbances import constant
from nlverify.sim.engine import SimulationSettings, simulate_batch
from nlverify.spec.load import load_spec_file, load_spec_text
from tests.conftest import SPECS
from tests.test_sweep_one_kernel import _systems as runtime_system


@pytest.fixture(scope="module")
def example11():
    return build_system(load_spec_file(SPECS / "example11.yaml"))


def test_model_key_is_printed_once_per_group(example11, monkeypatch) -> None:
    printed = []
    original = compiled_model.numeric_inverses  # called once per Group key printed

    def counting(exprs):
        printed.append(exprs)
        return original(exprs)

    monkeypatch.setattr(compiled_model, "numeric_inverses", counting)
    model = sim_model(example11, "continuous")
    fresh = dataclasses.replace(model)  # a model of its own, its groups not yet printed
    fresh = dataclasses.replace(fresh, rhs=dataclasses.replace(fresh.rhs),
                                signals=dataclasses.replace(fresh.signals))
    keys = {fresh.key() for _ in range(50)}
    assert len(keys) == 1 and len(printed) == len(fresh.groups()) == 2
    # a model derived with other nominal values shares the printed groups
    derived = dataclasses.replace(fresh, p_nominal=fresh.p_nominal + 1.0)
    assert derived.key() == fresh.key() and len(printed) == 2
    # a model with another expression has another key
    other = dataclasses.replace(fresh, rhs=dataclasses.replace(
        fresh.rhs, exprs=tuple(-e for e in fresh.rhs.exprs)))
    assert other.key() != fresh.key() and len(printed) == 3


def test_a_runtime_view_is_one_model_per_system() -> None:
    # x' = -x + a + u with a a runtime value
    one, two = (runtime_system({"a": v}, ["a"])[1] for v in (0.25, 1 / 3))
    model = sim_model(one)
    assert sim_model(one) is model and model.p_nominal.tolist() == [0.25]
    other = sim_model(two)
    assert other is not model and other.p_nominal.tolist() == [1 / 3]
    assert other.key() == model.key()  # one kernel for both values


def test_one_family_selected_from_merged_cases_runs_as_the_random_stage(example11) -> None:
    loop = example11.loop
    cases = random_cases(loop, ["constant", "noise", "piecewise"], 9, seed=3, horizon=5.0)
    assert cases.batch.family == "mixed"
    rows = np.flatnonzero(np.array(cases.labels) == "constant")
    sub = cases.select(rows)  # as classify selects the escapes
    assert sub.batch.family == "mixed" and "amplitude" in sub.batch.params
    ((together, compact),) = sub.groups()
    assert together.tolist() == list(range(len(rows)))
    assert compact.family == "constant" and sorted(compact.params) == ["offset"]
    for t in (0.0, 0.7, 1.0, 3.3):  # the dropped terms are exact zeros
        assert np.array_equal(sub.evaluate(t), sub.batch.evaluate(t))
    # the random stage ran these cases in their family's group: the same trajectories,
    # bit for bit (the merged form's levels split steps at jumps no constant signal has)
    (stage_rows, stage_batch), = [(r, b) for r, b in cases.groups() if b.family == "constant"]
    assert stage_rows.tolist() == rows.tolist()
    settings = SimulationSettings(horizon=5.0, divergence_threshold=10.0)
    got = simulate_batch(example11, compact, settings, x0=sub.x0)
    stage = simulate_batch(example11, stage_batch, settings, x0=cases.x0[rows])
    for name in ("sup_state", "sup_y", "sup_u", "sup_error", "final_error", "final_state",
                 "escape_time"):
        assert np.array_equal(getattr(got, name), getattr(stage, name), equal_nan=True), name


def test_a_run_without_exits_has_the_same_metrics_and_no_replay() -> None:
    # x' = sqrt(x) - 1 + b from x(0) = 1/2 under constant biases b < 1: x reaches 0 and
    # sqrt its domain's edge at t* = -2 s0 - 2 c ln(1 - s0 / c), c = 1 - b, s0 = sqrt(1/2)
    system = build_system(load_spec_text("""nlverify: 1
name: domain-sqrt
plant:
  states: {x: 0.5}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "sqrt(x) - 1 + u"}
controller: {map: "0*y"}
disturbances: {u1: {bound: 0.1}}
""", "sqrt.yaml"))
    b = np.array([-0.1, 0.0, 0.1])
    batch = constant(np.column_stack([b, np.zeros(3)]))  # (u1, u2), u2 = 0
    settings = SimulationSettings(horizon=5.0)
    told = simulate_batch(system, batch, settings)
    quiet = simulate_batch(system, batch, settings, exits=False)
    s0, c = np.sqrt(0.5), 1.0 - b
    assert told.escape_time == pytest.approx(-2 * s0 - 2 * c * np.log(1 - s0 / c), abs=2e-3)
    assert sorted(told.domain) == [0, 1, 2] and quiet.domain == {}
    for name in ("sup_state", "sup_y", "sup_u", "sup_error", "final_error", "final_state",
                 "escape_time"):
        assert np.array_equal(getattr(told, name), getattr(quiet, name), equal_nan=True)
