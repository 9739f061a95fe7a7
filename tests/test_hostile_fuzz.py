"""Hypothesis: whatever bytes or YAML trees reach the loader (and the model builder), the
answer is a spec or the tool's own user error, never another exception, and it is quick."""

from __future__ import annotations

import copy
from typing import Any

import sympy as sp
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nlverify.errors import UserError
from nlverify.expr.parse import Namespace, parse_expression
from nlverify.model.build import build_system
from nlverify.pipeline import plan_checks
from nlverify.spec.load import LoadedSpec, load_spec_text
from tests.hang import no_hang

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])

L_SPEC: dict[str, Any] = {
    "nlverify": 1, "name": "fuzz",
    "plant": {"class": "L", "output": ["y"], "M": "identity",
              "P": {"tf": {"num": [1], "den": [1, 0]}}, "F": ["y**2"]},
    "controller": {"undo": {"C_P": {"gain": 1}}},
    "disturbances": {"u1": {"bound": 1.0}, "u2": {"bound": 1.0}},
    "checks": ["structure"],
}
ODE_SPEC: dict[str, Any] = {
    "nlverify": 1, "name": "fuzz-ode", "parameters": {"k": 2.0},
    "plant": {"states": {"x1": 0, "x2": 0}, "inputs": ["u"], "outputs": {"y": "x1"},
              "functions": {"f": "-s**2"},
              "dynamics": {"x1": "x2 + f(x1)", "x2": "-k*x1 - x2 + u"}},
    "controller": {"tf": {"num": [1], "den": [1, 2]}, "sampling": {"rate_hz": 100}},
    "reference": {"step": 1.0},
    "checks": {"structure": {"samples": 50}},
}
PATHS = {
    "L": [("plant",), ("plant", "F"), ("plant", "F", 0), ("plant", "P"), ("plant", "P", "tf"),
          ("plant", "P", "tf", "den"), ("plant", "M"), ("plant", "output"), ("controller",),
          ("controller", "undo", "C_P"), ("disturbances",), ("disturbances", "u2"),
          ("disturbances", "u2", "bound"), ("checks",), ("name",), ("seed",), ("expect",)],
    "ode": [("parameters",), ("parameters", "k"), ("plant", "states"), ("plant", "states", "x1"),
            ("plant", "dynamics", "x1"), ("plant", "dynamics"), ("plant", "functions"),
            ("plant", "functions", "f"), ("plant", "outputs", "y"), ("plant", "inputs"),
            ("controller", "sampling"), ("controller", "sampling", "rate_hz"), ("reference",),
            ("checks",), ("checks", "structure"), ("checks", "structure", "samples"),
            ("plant", "bounds")],
}

EXPR_ALPHABET = "xy12.e+-*/() ,_"
expressions = st.one_of(
    st.text(alphabet=EXPR_ALPHABET, max_size=40),
    st.lists(st.sampled_from(["x1", "x2", "u", "k", "f(", "sin(", "tanh(", "sat(", "diff(",
                              "(", ")", ",", "+", "-", "*", "/", "**", "9", "0.5", "1e300",
                              "2", "pi", "__", ".", "[", "'"]),
             max_size=25).map("".join),
)
scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(),
                    st.text(max_size=12), expressions)
trees = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.one_of(st.sampled_from(["num", "den", "gain", "tf", "bound", "map",
                                               "x1", "states", "rate_hz", "class"]),
                              st.text(max_size=8)), inner, max_size=4)), max_leaves=12)


def _answer(data: bytes | str) -> LoadedSpec | None:
    """Load (and build, and plan) ``data``; the tool's own user errors are fine."""
    try:
        with no_hang("a fuzzed spec"):  # typical inputs take a few milliseconds
            loaded = load_spec_text(data, "fuzz.yaml")
            build_system(loaded)
            plan_checks(loaded)
    except UserError as exc:
        # a user error names the file it is about, and exits 2
        assert str(exc).startswith("fuzz.yaml") and exc.exit_code == 2, str(exc)
        loaded = None
    return loaded


def _set(tree: dict[str, Any], path: tuple[str | int, ...], value: Any) -> dict[str, Any]:
    out = copy.deepcopy(tree)
    node = out
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return out


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes(data: bytes) -> None:
    _answer(data)


@FUZZ
@given(st.text(alphabet="abnlverify:1 -[]{},&*!|>'\"#%@`\n\t0.e+~?<=\\\u00e9\ufeff", max_size=200))
def test_random_yaml_like_text(text: str) -> None:
    _answer("nlverify: 1\n" + text)


@FUZZ
@given(trees)
def test_random_small_yaml_trees(tree: Any) -> None:
    _answer(yaml.safe_dump(tree, allow_unicode=True))


@FUZZ
@given(st.sampled_from(["L", "ode"]), st.data())
def test_valid_specs_with_one_part_replaced_by_a_random_tree(kind: str, data: st.DataObject
                                                             ) -> None:
    base = L_SPEC if kind == "L" else ODE_SPEC
    path = data.draw(st.sampled_from(PATHS[kind]))
    tree = _set(base, path, data.draw(trees))
    _answer(yaml.safe_dump(tree, allow_unicode=True, sort_keys=False))


def test_the_fuzz_bases_are_valid() -> None:
    for base in (L_SPEC, ODE_SPEC):
        assert _answer(yaml.safe_dump(base, sort_keys=False)) is not None


@FUZZ
@given(expressions)
def test_random_expressions(text: str) -> None:
    x1, x2, u, k, s = sp.symbols("x1 x2 u k s", real=True)
    from nlverify.expr.parse import UserFunction

    ns = Namespace({"x1": x1, "x2": x2, "u": u, "k": k},
                   {"f": UserFunction("f", (s,), -s**2)})
    try:
        with no_hang(repr(text)):
            result = parse_expression(text, ns)
        assert isinstance(result, sp.Basic)
    except UserError:
        pass
