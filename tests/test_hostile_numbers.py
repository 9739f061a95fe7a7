"""Numbers and ranges: NaN and infinities refused wherever a finite number is meant,
integers that must be integers refused as floats, strings or booleans, cross-field checks
naming both fields."""

from __future__ import annotations

import json
from pathlib import Path

import pydantic
import pytest

from nlverify.spec.models import Count, Integer, Seed, ordered

SPEC = """nlverify: 1
name: numbers
parameters: {k: 1.0}
plant:
  states: {x1: 0.0, x2: 0.0}
  inputs: [u]
  outputs: {y: x1}
  BOUNDS
  dynamics: {x1: "x2", x2: "-k*x1 - x2 + u"}
controller:
  tf: {num: [1.0], den: [1.0, 2.0]}
  SAMPLING
disturbances:
  u1: {bound: 0.5}
reference: {step: 1.0}
SEED
checks:
  structure: {samples: 100, radius: 10.0}
"""


def _write(tmp_path: Path, old: str = "", new: str = "", **parts: str) -> Path:
    text = SPEC
    for key in ("BOUNDS", "SAMPLING", "SEED"):
        text = text.replace(key, parts.get(key.lower(), f"# {key.lower()}"))
    if old:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "n.yaml"
    path.write_text(text)
    return path


def _refused(run_cli, path: Path) -> dict:
    code, out, err = run_cli("validate", str(path), "--json")
    assert code == 2, (out, err)
    return json.loads(out)


def test_the_base_spec_is_valid(run_cli, tmp_path: Path) -> None:
    code, _, err = run_cli("validate", str(_write(tmp_path, bounds="bounds: {x1: [-5, 5]}",
                                                   sampling="sampling: {rate_hz: 400}",
                                                   seed="seed: 7")))
    assert code == 0, err


@pytest.mark.parametrize("bad", [".nan", ".NaN", ".inf", "-.inf", "+.INF", "1e400", "-1e999"])
@pytest.mark.parametrize(("old", "new", "field"), [
    ("{k: 1.0}", "{k: BAD}", "parameters.k"),
    ("{x1: 0.0,", "{x1: BAD,", "plant.states.x1"),
    ("num: [1.0]", "num: [BAD]", "controller.tf.num[0]"),
    ("{bound: 0.5}", "{bound: BAD}", "disturbances.u1.bound"),
    ("{step: 1.0}", "{step: BAD}", "reference.step"),
    ("radius: 10.0", "radius: BAD", "checks.structure.radius"),
])
def test_non_finite_numbers_are_refused_everywhere(run_cli, tmp_path: Path, bad: str, old: str,
                                                   new: str, field: str) -> None:
    data = _refused(run_cli, _write(tmp_path, old, new.replace("BAD", bad)))
    assert data["field"] == field
    assert "finite" in data["message"] or "infinity" in data["message"]


def test_nan_written_as_text_is_not_a_number(run_cli, tmp_path: Path) -> None:
    data = _refused(run_cli, _write(tmp_path, "{k: 1.0}", "{k: nan}"))
    assert data["field"] == "parameters.k" and "the text 'nan'" in data["message"]


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999"])
def test_set_refuses_non_finite_overrides(run_cli, tmp_path: Path, value: str) -> None:
    code, _, err = run_cli("check", str(_write(tmp_path)), "--set", f"k={value}", "--no-store")
    assert code == 2 and "finite" in err and err.count("\n") == 1


@pytest.mark.parametrize(("value", "words"), [
    ("7.0", "got the number 7.0"), ("7e0", "got the number 7.0"), ('"7"', "the text '7'"),
    ("true", "the boolean true"), ("-1", "at least 0"),
    ("9223372036854775808", "at most 9223372036854775807"),
])
def test_seed_must_be_a_non_negative_integer(run_cli, tmp_path: Path, value: str,
                                             words: str) -> None:
    data = _refused(run_cli, _write(tmp_path, seed=f"seed: {value}"))
    assert data["field"] == "seed" and words in data["message"]


@pytest.mark.parametrize(("value", "words"), [
    ("100.0", "expected an integer"), ("1e2", "expected an integer"), ('"100"', "the text"),
    ("false", "the boolean false"),
])
def test_sample_counts_of_checks_are_strict_integers(run_cli, tmp_path: Path, value: str,
                                                     words: str) -> None:
    data = _refused(run_cli, _write(tmp_path, "samples: 100", f"samples: {value}"))
    assert data["field"] == "checks.structure.samples" and words in data["message"]
    assert data["line"] == 18


def test_montecarlo_options_are_strict_too(run_cli, tmp_path: Path) -> None:
    path = _write(tmp_path, "structure: {samples: 100, radius: 10.0}",
                  "montecarlo: {samples: 50.0}")
    data = _refused(run_cli, path)
    assert data["field"] == "checks.montecarlo.samples" and "integer" in data["message"]
    path = _write(tmp_path, "structure: {samples: 100, radius: 10.0}",
                  "montecarlo: {adversarial: 1}")
    assert "true or false" in _refused(run_cli, path)["message"]


class _Counts(pydantic.BaseModel):
    n: Count = 1
    i: Integer = 0
    seed: Seed = 0


@pytest.mark.parametrize("value", [1.0, 2.5, "3", True, False, None, [1]])
def test_strict_integer_types_refuse_coercions(value: object) -> None:
    for field in ("n", "i", "seed"):
        with pytest.raises(pydantic.ValidationError, match="expected an integer"):
            _Counts.model_validate({field: value})


def test_strict_integer_types_accept_integers_in_range() -> None:
    assert _Counts.model_validate({"n": 3, "i": -4, "seed": 2**63 - 1}) == \
        _Counts(n=3, i=-4, seed=2**63 - 1)
    with pytest.raises(pydantic.ValidationError, match="greater than or equal to 1"):
        _Counts.model_validate({"n": 0})


# ---------------------------------------------------------------- cross-field checks

def test_ordered_names_both_fields() -> None:
    ordered(0.1, 20.0, "step", "horizon")
    with pytest.raises(ValueError, match=r"'step' \(30\) must be less than 'horizon' \(20\)"):
        ordered(30.0, 20.0, "step", "horizon")
    with pytest.raises(ValueError, match="'lower'"):
        ordered(1.0, 1.0, "lower", "upper")


@pytest.mark.parametrize(("bounds", "words"), [
    ("bounds: {x1: [5, -5]}", "'bounds.x1[0]' (5) must be less than 'bounds.x1[1]' (-5)"),
    ("bounds: {x1: [2, 2]}", "'bounds.x1[0]' (2) must be less than 'bounds.x1[1]' (2)"),
    ("bounds: {x2: [1, 5]}", "the initial value 'states.x2' (0) lies outside 'bounds.x2' [1, 5]"),
    ("bounds: {x3: [-1, 1]}", "'x3' names no state"),
    ("bounds: {x1: [-1]}", "at least 2"),
    ("bounds: {x1: [-1, .nan]}", "not a finite number"),
])
def test_state_bounds_are_ordered_and_hold_the_initial_state(run_cli, tmp_path: Path,
                                                            bounds: str, words: str) -> None:
    data = _refused(run_cli, _write(tmp_path, bounds=bounds))
    assert data["field"].startswith("plant.bounds") and data["line"] == 8
    assert words in data["message"]


@pytest.mark.parametrize("rate", ["0", "-400", "0.0"])
def test_sampling_rate_must_be_positive(run_cli, tmp_path: Path, rate: str) -> None:
    data = _refused(run_cli, _write(tmp_path, sampling=f"sampling: {{rate_hz: {rate}}}"))
    assert data["field"] == "controller.sampling.rate_hz"
    assert "greater than 0" in data["message"]


def test_transient_must_be_shorter_than_the_horizon(run_cli, tmp_path: Path) -> None:
    path = _write(tmp_path, "structure: {samples: 100, radius: 10.0}",
                  "montecarlo: {horizon: 5.0, transient: 8.0}")
    data = _refused(run_cli, path)
    assert data["field"] == "checks.montecarlo"
    assert "transient (8)" in data["message"] and "horizon (5)" in data["message"]


def test_step_must_be_shorter_than_the_horizon(run_cli, tmp_path: Path) -> None:
    path = _write(tmp_path, "structure: {samples: 100, radius: 10.0}",
                  "montecarlo: {horizon: 5.0, dt: 10.0}")
    data = _refused(run_cli, path)
    assert data["field"] == "checks.montecarlo"
    assert data["message"] == "'dt' (10) must be less than 'horizon' (5)"
