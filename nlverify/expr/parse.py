"""Parse spec expressions through a whitelist of Python ``ast`` nodes into sympy.

Spec text is never evaluated: ``ast.parse`` only builds a syntax tree (no code object is
made or run), and every node outside the whitelist is refused with the offending token.
Numeric subtrees are folded with guarded float arithmetic before sympy sees them, so
``9**9**9`` is refused instead of computed.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import re
from collections.abc import Mapping

import sympy as sp

from nlverify.errors import ExpressionError
from nlverify.expr.functions import KNOWN_FUNCTIONS, RESERVED_NAMES

MAX_LENGTH = 2000
MAX_DEPTH = 60
MAX_MAGNITUDE = 1e300  # of any all-numeric subexpression
MAX_SYMBOLIC_EXPONENT = 64
PARSE_FILENAME = "<nlverify-expression>"  # marks the AST-only parse for audit hooks

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclasses.dataclass(frozen=True)
class UserFunction:
    """A function the spec defines, e.g. ``f(s) = -s**2``, inlined where it is called."""

    name: str
    args: tuple[sp.Symbol, ...]
    body: sp.Expr

    def apply(self, values: list[sp.Expr]) -> sp.Expr:
        return self.body.xreplace(dict(zip(self.args, values, strict=True)))


@dataclasses.dataclass(frozen=True)
class Namespace:
    """What names mean inside an expression: symbols (or substitutes) and user functions."""

    names: Mapping[str, sp.Expr]
    functions: Mapping[str, UserFunction] = dataclasses.field(default_factory=dict)

    def with_names(self, extra: Mapping[str, sp.Expr]) -> Namespace:
        return Namespace({**self.names, **extra}, self.functions)


def is_valid_identifier(name: str) -> bool:
    """ASCII identifiers only: look-alike letters from other scripts are refused."""
    return bool(_IDENTIFIER.match(name)) and not name.startswith("__")


def parse_expression(text: str | int | float, namespace: Namespace) -> sp.Expr:
    """Parse one expression of the spec language into a sympy expression.

    Parameters
    ----------
    text
        The expression, e.g. ``"x2 + theta*f(x1)"``; numbers are accepted as they are.
    namespace
        The names and functions the expression may use.

    Raises
    ------
    ExpressionError
        Naming the expression and the offending token.
    """
    if isinstance(text, bool):
        raise ExpressionError("expected an expression, got a boolean", expression=str(text))
    if isinstance(text, int | float):
        return _number(text, str(text))
    if not isinstance(text, str):
        raise ExpressionError(f"expected an expression, got {type(text).__name__}")
    _precheck(text)
    try:
        tree = ast.parse(text.strip(), filename=PARSE_FILENAME, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(
            f"'{text}' is not a valid expression ({exc.msg})", expression=text
        ) from None
    except (RecursionError, MemoryError, ValueError):
        raise ExpressionError(f"'{_short(text)}' is too deeply nested", expression=text) from None
    return _Builder(text, namespace).build(tree.body, 0)


def _short(text: str) -> str:
    return text if len(text) <= 60 else text[:57] + "..."


def _precheck(text: str) -> None:
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"expression of {len(text)} characters is longer than the limit of {MAX_LENGTH}",
            expression=_short(text),
        )
    for ch in text:
        if ord(ch) > 127:
            raise ExpressionError(
                f"'{_short(text)}' contains the non-ASCII character {ch!r} (U+{ord(ch):04X}); "
                "names and operators must be plain ASCII",
                expression=text,
                token=ch,
            )
        if ord(ch) < 32 and ch not in " \t\n":
            raise ExpressionError(
                f"'{_short(text)}' contains the control character U+{ord(ch):04X}",
                expression=text,
                token=ch,
            )
    depth = 0
    for ch in text:
        depth += ch == "("
        depth -= ch == ")"
        if depth > MAX_DEPTH:
            raise ExpressionError(
                f"'{_short(text)}' nests parentheses deeper than {MAX_DEPTH}", expression=text
            )


def _number(value: int | float, literal: str) -> sp.Expr:
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ExpressionError(f"'{literal}' is not a finite number", expression=literal)
        if abs(value) > MAX_MAGNITUDE:
            raise ExpressionError(f"'{literal}' is too large", expression=literal)
        # Exact rationals keep symbolic cancellation exact (y**3 - (y + d)**3).
        return sp.Rational(repr(value))
    if abs(value) > MAX_MAGNITUDE:
        raise ExpressionError(f"'{literal}' is too large", expression=literal)
    return sp.Integer(value)


class _Builder:
    """Walks a whitelisted AST, folding numeric subtrees with guarded float arithmetic."""

    def __init__(self, text: str, namespace: Namespace) -> None:
        self.text = text
        self.namespace = namespace

    def fail(self, message: str, token: str) -> ExpressionError:
        return ExpressionError(f"in '{_short(self.text)}': {message}", expression=self.text,
                               token=token)

    def build(self, node: ast.AST, depth: int) -> sp.Expr:
        if depth > MAX_DEPTH:
            raise self.fail(f"nesting deeper than {MAX_DEPTH}", "")
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, int | float):
                raise self.fail(f"the literal {node.value!r} is not a number", repr(node.value))
            return _number(node.value, ast.get_source_segment(self.text, node) or "")
        if isinstance(node, ast.Name):
            return self.name(node.id)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            operand = self.build(node.operand, depth + 1)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp):
            return self.binop(node, depth)
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        raise self.fail(
            f"{_describe(node)} is not allowed; use numbers, names, + - * / ** and calls of "
            "known functions",
            _describe(node),
        )

    def name(self, name: str) -> sp.Expr:
        if name.startswith("__"):
            raise self.fail(f"the name '{name}' is not allowed", name)
        if name in self.namespace.names:
            return self.namespace.names[name]
        if name == "pi":
            return sp.pi
        if name in KNOWN_FUNCTIONS or name in self.namespace.functions:
            raise self.fail(f"'{name}' is a function; call it, e.g. {name}(x)", name)
        known = ", ".join(sorted(self.namespace.names)) or "none"
        raise self.fail(f"undefined symbol '{name}' (known here: {known})", name)

    def binop(self, node: ast.BinOp, depth: int) -> sp.Expr:
        left = self.build(node.left, depth + 1)
        right = self.build(node.right, depth + 1)
        op = node.op
        if isinstance(op, ast.Pow):
            return self.power(left, right)
        if left.is_number and right.is_number:
            self.check_magnitude(left, right, op)
        if isinstance(op, ast.Add):
            return left + right
        if isinstance(op, ast.Sub):
            return left - right
        if isinstance(op, ast.Mult):
            return left * right
        if isinstance(op, ast.Div):
            if right.is_number and right == 0:
                raise self.fail("division by zero", "/")
            return left / right
        raise self.fail(f"the operator {_describe(op)} is not allowed", _describe(op))

    def check_magnitude(self, left: sp.Expr, right: sp.Expr, op: ast.operator) -> None:
        try:
            a, b = float(left), float(right)
            value = {ast.Add: a + b, ast.Sub: a - b, ast.Mult: a * b}.get(type(op), 0.0)
        except (OverflowError, TypeError):
            value = math.inf
        if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            raise self.fail("a numeric subexpression is too large", "")

    def power(self, base: sp.Expr, exponent: sp.Expr) -> sp.Expr:
        if not exponent.is_number:
            return base**exponent
        try:
            e = float(exponent)
        except TypeError:
            raise self.fail("the exponent is not a real number", "**") from None
        if base.is_number:
            try:
                value = math.pow(float(base), e)
            except (OverflowError, ValueError, ZeroDivisionError, TypeError):
                raise self.fail("a numeric power is too large or undefined", "**") from None
            if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
                raise self.fail("a numeric power is too large", "**")
        elif abs(e) > MAX_SYMBOLIC_EXPONENT:
            raise self.fail(
                f"the exponent {e:g} is larger than the limit of {MAX_SYMBOLIC_EXPONENT}", "**"
            )
        return base**exponent

    def call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            raise self.fail(f"calling {_describe(node.func)} is not allowed", _describe(node.func))
        name = node.func.id
        if node.keywords:
            raise self.fail(f"keyword arguments in the call of '{name}' are not allowed", name)
        if name == "diff":
            return self.diff(node, depth)
        args = [self.build(a, depth + 1) for a in node.args]
        user = self.namespace.functions.get(name)
        if user is not None:
            if len(args) != len(user.args):
                raise self.fail(
                    f"'{name}' takes {len(user.args)} argument(s), got {len(args)}", name
                )
            return user.apply(args)
        known = KNOWN_FUNCTIONS.get(name)
        if known is None:
            options = ", ".join(sorted(set(KNOWN_FUNCTIONS) | set(self.namespace.functions)))
            raise self.fail(f"unknown function '{name}' (known: {options}, diff)", name)
        if len(args) < known.min_args or (known.max_args is not None and len(args) >
                                          known.max_args):
            want = (str(known.min_args) if known.max_args == known.min_args
                    else f"at least {known.min_args}")
            raise self.fail(f"'{name}' takes {want} argument(s), got {len(args)}", name)
        result = known.build(*args)
        if result.is_number and not result.is_finite:
            raise self.fail(f"'{name}' of these constants is undefined", name)
        return result

    def diff(self, node: ast.Call, depth: int) -> sp.Expr:
        if len(node.args) not in (2, 3):
            raise self.fail("diff takes (expression, variable[, order])", "diff")
        expr = self.build(node.args[0], depth + 1)
        var = self.build(node.args[1], depth + 1)
        if not isinstance(var, sp.Symbol):
            raise self.fail("the second argument of diff must be a variable name", "diff")
        order = 1
        if len(node.args) == 3:
            arg = node.args[2]
            if not (isinstance(arg, ast.Constant) and type(arg.value) is int and
                    1 <= arg.value <= 8):
                raise self.fail("the order of diff must be an integer from 1 to 8", "diff")
            order = arg.value
        return sp.diff(expr, var, order)


def _describe(node: ast.AST) -> str:
    names = {
        ast.Attribute: "attribute access", ast.Subscript: "subscripts", ast.Lambda: "lambda",
        ast.Compare: "comparison", ast.BoolOp: "boolean operators", ast.IfExp: "if-expressions",
        ast.ListComp: "comprehensions", ast.GeneratorExp: "comprehensions",
        ast.List: "lists", ast.Tuple: "tuples", ast.Dict: "dicts", ast.Set: "sets",
        ast.Starred: "starred arguments", ast.Mod: "'%'", ast.FloorDiv: "'//'",
        ast.MatMult: "'@'", ast.BitAnd: "'&'", ast.BitOr: "'|'", ast.BitXor: "'^'",
        ast.LShift: "'<<'", ast.RShift: "'>>'", ast.NamedExpr: "assignment expressions",
        ast.Await: "await", ast.JoinedStr: "f-strings",
    }
    return names.get(type(node), type(node).__name__)
