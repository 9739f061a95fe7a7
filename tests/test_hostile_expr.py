"""Expression language limits: whitelisted nodes, ASCII identifiers checked before Python's
parser normalizes them, caps on length, nesting and numeric size, arity, reserved names."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest
import sympy as sp

from nlverify.errors import ExpressionError
from nlverify.expr import parse, syntax
from nlverify.expr.parse import Namespace, UserFunction, parse_expression
from tests.hang import no_hang

x, y = sp.symbols("x y", real=True)
NS = Namespace({"x": x, "y": y})

ODE = """nlverify: 1
name: expr
plant:
  states: {x1: 0, x2: 0}
  inputs: [u]
  outputs: {y: x1}
  parameters: PARAMS
  dynamics: {x1: "x2", x2: "DYN"}
controller:
  gain: 1
"""


def _spec(tmp_path: Path, dyn: str = "-x1 - x2 + u", params: str = "{}") -> Path:
    path = tmp_path / "e.yaml"
    path.write_text(ODE.replace("DYN", dyn).replace("PARAMS", params), encoding="utf-8")
    return path


def _refused(run_cli, path: Path) -> dict:
    code, out, err = run_cli("validate", str(path), "--json")
    assert code == 2, (out, err)
    return json.loads(out)


def test_python_normalizes_lookalike_identifiers_so_the_ascii_check_comes_first() -> None:
    # NFKC: CPython's parser reads the fullwidth 'ｘ' (U+FF58) as 'x'. A look-alike must be
    # refused, not silently turned into another (declared) name.
    tree = ast.parse("\uff58 + 1", mode="eval")
    assert isinstance(tree.body, ast.BinOp) and tree.body.left.id == "x"  # type: ignore
    for text in ("\uff58 + 1", "\u0445 + 1", "x\u2081", "\u212a*x"):  # fullwidth, Cyrillic,
        with pytest.raises(ExpressionError, match="non-ASCII"):  # subscript, Kelvin sign
            parse_expression(text, NS)


def test_non_ascii_never_reaches_ast_parse(monkeypatch: pytest.MonkeyPatch) -> None:
    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("ast.parse was called on non-ASCII text")

    monkeypatch.setattr(parse.ast, "parse", forbidden)
    with pytest.raises(ExpressionError, match="U\\+FF58"):
        parse_expression("\uff58", NS)


def test_lookalike_in_a_spec_is_refused_through_the_cli(run_cli, tmp_path: Path) -> None:
    data = _refused(run_cli, _spec(tmp_path, "-\u0445" + "1 + u"))
    assert data["field"] == "plant.dynamics.x2" and data["line"] == 8
    assert "U+0445" in data["message"]


@pytest.mark.parametrize("text", [
    "x.__class__", "__import__('os')", "(lambda: 1)()", "x[0]", "x if y else 1", "x and y",
    "x < y", "x % 2", "x // 2", "x @ y", "x ^ y", "~x", "not x", "'abc'", "b'x'", "f'{x}'",
    "1j", "[x]", "(x, y)", "{x: 1}", "{x}", "[i for i in x]", "x := 1", "*x", "...", "None",
    "True", "open('f')", "eval('1')", "getattr(x, 'y')", "sin(x=1)", "__builtins__",
])
def test_only_whitelisted_nodes(text: str) -> None:
    with pytest.raises(ExpressionError):
        parse_expression(text, NS)


@pytest.mark.parametrize("text", [
    "9**9**9", "2**2**2**2**2**2", "(2**2**2**2**2)**2", "10**10**10", "0.5**(10**200)",
    "(3/7)**(10**100)", "1.0000001**(10**9)", "exp(exp(exp(10)))", "exp(1000)",
    "1e300*1e300", "1/1e-300/1e-300", "1e-200*1e-200", "1e999", "1e-400",
    "9" * 400, "x**(10**100)", "x**65", "(x+1)**1000",
])
def test_huge_numeric_subexpressions_are_refused_at_once(text: str) -> None:
    with no_hang(text), pytest.raises(ExpressionError):  # computed, it would take hours
        parse_expression(text, NS)


@pytest.mark.parametrize(("text", "value"), [
    ("2**10", sp.Integer(1024)), ("2**2**2**2", sp.Integer(65536)), ("1.5e3*x", 1500 * x),
    ("1e300/1e299", sp.Integer(10)), ("(-1)**(10**200)", sp.Integer(1)), ("1**(10**300)", 1),
    ("2**0.5", sp.sqrt(2)), ("x**64", x**64), ("0**0", 1), ("1_000", 1000),
])
def test_numeric_folding_keeps_exact_values(text: str, value: sp.Expr) -> None:
    assert sp.simplify(parse_expression(text, NS) - value) == 0


def test_length_and_nesting_caps() -> None:
    with pytest.raises(ExpressionError, match="longer than the limit"):
        parse_expression("x" + "+x" * syntax.MAX_LENGTH, NS)
    for text in ("(" * 61 + "x" + ")" * 61, "-" * 100 + "x", "x" + "**x" * 100,
                 "sin(" * 61 + "x" + ")" * 61, "[" * 100 + "x" + "]" * 100):
        with pytest.raises(ExpressionError, match="deeper than"):
            parse_expression(text, NS)
    assert parse_expression("(" * 59 + "x" + ")" * 59, NS) == x


def test_a_long_flat_sum_is_not_deep() -> None:
    # 999 terms: a left-leaning AST of depth 999, built iteratively (no RecursionError).
    assert parse_expression("+".join(["x"] * 999), NS) == 999 * x
    assert parse_expression("1" + "+1" * 999, NS) == 1000


def test_inlined_user_functions_are_size_capped_before_they_are_built() -> None:
    s = sp.Symbol("s", real=True)
    functions: dict[str, UserFunction] = {}
    previous = None
    for i in range(4):
        body = "sin(s) + cos(s)" if previous is None else \
            f"{previous}({previous}(s) + 1) + {previous}(2*s)"
        functions[f"f{i}"] = UserFunction(f"f{i}", (s,), parse_expression(
            body, Namespace({"s": s}, dict(functions))))
        previous = f"f{i}"
    with no_hang("inlining f3"), pytest.raises(ExpressionError, match="expands to"):
        parse_expression("f3(f3(s) + 1) + f3(2*s)", Namespace({"s": s}, functions))


@pytest.mark.parametrize("text", [
    "diff(tanh(tanh(tanh(tanh(x)))), x, 8)",
    "diff(" + "sin(" * 20 + "x" + ")" * 20 + ", x, 8)",
    "diff(" + "*".join(f"(x+{i})" for i in range(1, 16)) + ", x, 3)",
])
def test_derivatives_are_size_capped_before_sympy_computes_them(
        text: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # Unguarded, sympy needs minutes for the first two and seconds for the third. Every
    # derivative sympy is asked for must be within the cap: the refusal comes first.
    computed: list[int] = []
    real_diff = sp.diff

    def counted_diff(expr: sp.Expr, *args: sp.Basic) -> sp.Expr:
        result = real_diff(expr, *args)
        computed.append(sum(1 for _ in sp.preorder_traversal(result)))
        return result

    monkeypatch.setattr(sp, "diff", counted_diff)
    with pytest.raises(ExpressionError, match="derivative would have"):
        parse_expression(text, NS)
    assert all(size <= parse.MAX_DERIVATIVE_SIZE for size in computed), computed


def test_small_derivatives_are_exact() -> None:
    # Closed forms: d^8/dx^8 exp(x^2) = 16 (16x^8 + 224x^6 + 840x^4 + 840x^2 + 105) exp(x^2)
    # (a Hermite polynomial), d^2/dx^2 tanh x = -2 tanh x (1 - tanh^2 x).
    hermite = 16 * (16 * x**8 + 224 * x**6 + 840 * x**4 + 840 * x**2 + 105) * sp.exp(x**2)
    assert sp.expand(parse_expression("diff(exp(x**2), x, 8)", NS) - hermite) == 0
    tanh2 = -2 * sp.tanh(x) * (1 - sp.tanh(x)**2)
    assert sp.expand(parse_expression("diff(tanh(x), x, 2)", NS) - tanh2) == 0


@pytest.mark.parametrize(("text", "words"), [
    ("sin(x, y)", "'sin' takes 1 argument(s), got 2"), ("sin()", "takes 1 argument(s), got 0"),
    ("min(x)", "at least 2"), ("diff(x)", "diff takes"), ("diff(x, 1)", "variable name"),
    ("diff(x, x, 9)", "from 1 to 8"), ("f(x)", "'f' takes 2 argument(s), got 1"),
    ("sin", "is a function"), ("f", "is a function"),
])
def test_arity_is_checked(text: str, words: str) -> None:
    a, b = sp.symbols("a b", real=True)
    ns = Namespace({"x": x, "y": y}, {"f": UserFunction("f", (a, b), a * b)})
    with pytest.raises(ExpressionError, match=words.replace("(", r"\(").replace(")", r"\)")):
        parse_expression(text, ns)


@pytest.mark.parametrize(("params", "name"), [
    ("{sin: 1.0}", "sin"), ("{tanh: 1.0}", "tanh"), ("{diff: 1.0}", "diff"),
    ("{lambda: 1.0}", "lambda"), ("{import: 1.0}", "import"), ("{None: 1.0}", "None"),
    ("{match: 1.0}", "match"), ("{t: 1.0}", "t"), ("{pi: 1.0}", "pi"), ("{r: 1.0}", "r"),
])
def test_names_that_shadow_functions_or_keywords_are_refused(run_cli, tmp_path: Path,
                                                             params: str, name: str) -> None:
    data = _refused(run_cli, _spec(tmp_path, params=params))
    assert data["field"] == f"plant.parameters.{name}" and data["line"] == 7
    assert "reserved" in data["message"]


def test_state_named_like_a_function_is_refused(run_cli, tmp_path: Path) -> None:
    path = _spec(tmp_path)
    path.write_text(path.read_text().replace("x1", "exp"))
    data = _refused(run_cli, path)
    assert data["field"] == "plant.states.exp" and "reserved" in data["message"]


def test_a_good_expression_still_builds(run_cli, tmp_path: Path) -> None:
    path = _spec(tmp_path, "-x1 - 2*x2 + sat(x1)**3 + 1.5e-3*tanh(x2) + u")
    code, _, err = run_cli("validate", str(path))
    assert code == 0, err


def test_malformed_syntax_is_refused_by_the_loader_without_importing_sympy(
        tmp_path: Path) -> None:
    # The loader checks the syntax itself; sympy (half a second to import) is not needed
    # to refuse attribute access, so such errors answer as fast as any other spec error.
    path = _spec(tmp_path, "x1.__class__")
    probe = ("import sys\nfrom nlverify.cli import main\ntry:\n    main(['validate', "
             f"{str(path)!r}])\nexcept SystemExit as exc:\n    assert exc.code == 2\n"
             "assert 'sympy' not in sys.modules, 'sympy was imported'\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert "plant.dynamics.x2: in 'x1.__class__': not allowed here: attribute access" in \
        result.stderr


def test_syntax_errors_in_a_function_definition_name_its_expr_field(run_cli,
                                                                     tmp_path: Path) -> None:
    text = ODE.replace("  parameters: PARAMS\n",
                       '  functions: {f: {args: [s], expr: "s[0]"}}\n').replace(
        "DYN", "f(x1)")
    path = tmp_path / "f.yaml"
    path.write_text(text)
    data = _refused(run_cli, path)
    assert (data["line"], data["field"]) == (7, "plant.functions.f.expr")
    assert "subscripts" in data["message"]
