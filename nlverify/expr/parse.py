"""Build sympy expressions from spec expressions whose syntax :mod:`.syntax` has checked.

Names are resolved in a :class:`Namespace` and the spec's own functions inlined. Every
all-numeric subexpression is first evaluated in guarded float arithmetic and refused
when it leaves [1e-300, 1e300] (or 0), before sympy computes it exactly, so ``9**9**9``,
``2**2**2**2**2**2`` or ``0.5**(10**200)`` are refused at once instead of computed. Chains
of + - * / are built iteratively, so a long sum is not mistaken for deep nesting.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import re
from collections.abc import Mapping

import sympy as sp

from nlverify.errors import ExpressionError
from nlverify.expr.functions import KNOWN_FUNCTIONS
from nlverify.expr.syntax import chain, expression_error, parse_tree, shorten

MAX_MAGNITUDE = 1e300  # of any all-numeric subexpression
MIN_MAGNITUDE = 1e-300  # of any nonzero all-numeric subexpression (below: underflow)
MAX_SYMBOLIC_EXPONENT = 64
MAX_NUMERIC_EXPONENT = 1024  # exact rational powers beyond this take unbounded time
MAX_TREE_SIZE = 20_000  # nodes of a built expression, counted as printed (no sharing)
MAX_DERIVATIVE_SIZE = 2_000  # estimated nodes of one diff() step (sympy's diff is slow)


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
    tree = parse_tree(text)
    text = text.strip()
    builder = _Builder(text, namespace)
    return builder.sized(builder.build(tree))


_NONZERO_MANTISSA = re.compile(r"[^eE]*[1-9]")


def exact(value: object) -> sp.Rational:
    """The exact rational a finite number is written as (0.1 -> 1/10).

    Reads the number's shortest repr with ``sp.Rational``; unlike ``sp.nsimplify`` this
    never hands a string to sympy's expression parser, which evaluates code.
    """
    if isinstance(value, sp.Rational):
        return value
    number = float(value)  # type: ignore[arg-type]
    if not math.isfinite(number):
        raise ValueError(f"{value!r} is not a finite number")
    return sp.Rational(repr(number))


def _number(value: int | float, literal: str) -> sp.Expr:
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ExpressionError(f"'{shorten(literal)}' is not a finite number",
                                  expression=literal)
        if abs(value) > MAX_MAGNITUDE:
            raise ExpressionError(f"'{shorten(literal)}' is too large (limit {MAX_MAGNITUDE:g})",
                                  expression=literal)
        # 1e-400 would silently read as 0: refuse underflow instead of changing the number.
        if (value == 0.0 and _NONZERO_MANTISSA.match(literal)) or \
                0.0 < abs(value) < MIN_MAGNITUDE:
            raise ExpressionError(f"'{shorten(literal)}' is too small for a float (below "
                                  f"{MIN_MAGNITUDE:g}); write 0 if you mean zero",
                                  expression=literal)
        # Exact rationals keep symbolic cancellation exact (y**3 - (y + d)**3).
        return sp.Rational(repr(value))
    if abs(value) > MAX_MAGNITUDE:
        raise ExpressionError(f"'{shorten(literal)}' is too large (limit {MAX_MAGNITUDE:g})",
                              expression=literal)
    return sp.Integer(value)


class _Builder:
    """Walks a whitelisted AST, folding numeric subtrees with guarded float arithmetic."""

    def __init__(self, text: str, namespace: Namespace) -> None:
        self.text = text
        self.lines = text.splitlines()
        self.namespace = namespace

    def segment(self, node: ast.expr) -> str:
        # ast.get_source_segment re-splits the whole text on every call (quadratic).
        if node.lineno == node.end_lineno and node.end_col_offset is not None:
            return self.lines[node.lineno - 1][node.col_offset:node.end_col_offset]
        return ast.get_source_segment(self.text, node) or ""

    def fail(self, message: str, token: str) -> ExpressionError:
        return expression_error(self.text, message, token)

    def build(self, node: ast.expr) -> sp.Expr:
        # The syntax is checked (parse_tree): only these node kinds, nesting bounded.
        if isinstance(node, ast.Constant):
            assert isinstance(node.value, int | float)
            return _number(node.value, self.segment(node))
        if isinstance(node, ast.Name):
            return self.name(node.id)
        if isinstance(node, ast.UnaryOp):
            operand = self.build(node.operand)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp):
            return self.binop(node)
        assert isinstance(node, ast.Call)
        return self.call(node)

    def name(self, name: str) -> sp.Expr:
        if name in self.namespace.names:
            return self.namespace.names[name]
        if name == "pi":
            return sp.pi
        if name in KNOWN_FUNCTIONS or name in self.namespace.functions:
            raise self.fail(f"'{name}' is a function; call it, e.g. {name}(x)", name)
        known = ", ".join(sorted(self.namespace.names)) or "none"
        raise self.fail(f"undefined symbol '{name}' (known here: {known})", name)

    def binop(self, node: ast.BinOp) -> sp.Expr:
        if isinstance(node.op, ast.Pow):
            return self.power(self.build(node.left), self.build(node.right))
        head, operands = chain(node)
        value = self.build(head)
        items = [(op, self.build(right)) for op, right in operands]
        # Runs of + - (or * /) become one sp.Add (sp.Mul): linear, not quadratic, in length.
        i = 0
        while i < len(items):
            additive = isinstance(items[i][0], ast.Add | ast.Sub)
            run = [value]
            while i < len(items) and isinstance(items[i][0], ast.Add | ast.Sub) == additive:
                run.append(self.operand(*items[i]))
                i += 1
            self.check_run(run, additive)
            value = sp.Add(*run) if additive else sp.Mul(*run)
        return value

    def operand(self, op: ast.operator, value: sp.Expr) -> sp.Expr:
        """``value`` as a term (+, -) or factor (*, /) of its run."""
        if isinstance(op, ast.Add | ast.Mult):
            return value
        if isinstance(op, ast.Sub):
            return -value
        if value.is_number and value == 0:
            raise self.fail("division by zero", "/")
        return 1 / value

    def check_run(self, run: list[sp.Expr], additive: bool) -> None:
        """Follow the numeric part of a sum or product in floats: sympy folds it exactly."""
        total = 0.0 if additive else 1.0
        for item in run:
            if item.is_number:
                x = self.numeric(item)
                try:
                    total = total + x if additive else total * x
                except OverflowError:
                    total = math.inf
                self.check_range(total, underflow=not additive and x != 0)

    def numeric(self, value: sp.Expr) -> float:
        """The float value of an all-numeric subexpression, refused if not a finite real."""
        if isinstance(value, sp.Rational):  # the common case, without evalf's cost
            number = complex(value.p / value.q)
            self.check_range(number.real)
            return number.real
        try:
            number = complex(value.evalf(17))
        except (TypeError, ValueError, OverflowError):
            raise self.fail("a numeric subexpression is not a finite real number", "") from None
        if number.imag != 0:
            raise self.fail("a numeric subexpression is not real", "")
        self.check_range(number.real)
        return number.real

    def check_range(self, value: float, underflow: bool = False) -> None:
        # Exact sympy arithmetic on numbers outside the float range costs unbounded time
        # and memory, and the value is meaningless to the float simulation anyway.
        if not math.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            raise self.fail(f"a numeric subexpression is too large (limit {MAX_MAGNITUDE:g})",
                            "")
        if (value == 0.0 and underflow) or 0.0 < abs(value) < MIN_MAGNITUDE:
            raise self.fail(f"a numeric subexpression is too small (below {MIN_MAGNITUDE:g}); "
                            "write 0 if you mean zero", "")

    def power(self, base: sp.Expr, exponent: sp.Expr) -> sp.Expr:
        if not exponent.is_number:
            return base**exponent
        e = self.numeric(exponent)
        if base.is_number:
            b = self.numeric(base)
            if b in (0.0, 1.0, -1.0):
                if b == 0.0 and e < 0:
                    raise self.fail("0 to a negative power is undefined", "**")
                if b == -1.0 and not float(e).is_integer():
                    raise self.fail("a numeric power is not real", "**")
            elif abs(e) > MAX_NUMERIC_EXPONENT:
                raise self.fail(f"the numeric exponent {e:g} is larger than the limit of "
                                f"{MAX_NUMERIC_EXPONENT}", "**")
            else:
                try:
                    value = math.pow(b, e)
                except OverflowError:
                    value = math.inf
                except ValueError:
                    raise self.fail("a numeric power is not real (negative base, fractional "
                                    "exponent)", "**") from None
                self.check_range(value, underflow=True)
        elif abs(e) > MAX_SYMBOLIC_EXPONENT:
            raise self.fail(
                f"the exponent {e:g} is larger than the limit of {MAX_SYMBOLIC_EXPONENT}", "**"
            )
        return base**exponent

    def sized(self, value: sp.Expr) -> sp.Expr:
        """Refuse a result whose printed form is huge or that holds a huge power."""
        self.check_size(_tree_size(value, {}, {}))
        for power in value.atoms(sp.Pow):  # x*x*...*x folds into x**n without power()
            e = power.exp
            if e.is_number and not power.base.is_number and abs(e) > MAX_SYMBOLIC_EXPONENT:
                raise self.fail(f"the power {power.base}**{e} has an exponent larger than the "
                                f"limit of {MAX_SYMBOLIC_EXPONENT}", "")
        return value

    def check_size(self, size: int) -> None:
        if size > MAX_TREE_SIZE:
            raise self.fail(f"the expression expands to {size} nodes (function calls inlined), "
                            f"more than the limit of {MAX_TREE_SIZE}", "")

    def call(self, node: ast.Call) -> sp.Expr:
        assert isinstance(node.func, ast.Name)
        name = node.func.id
        if name == "diff":
            return self.diff(node)
        user = self.namespace.functions.get(name)
        known = KNOWN_FUNCTIONS.get(name)
        if user is None and known is None:
            options = ", ".join(sorted(set(KNOWN_FUNCTIONS) | set(self.namespace.functions)))
            raise self.fail(f"unknown function '{name}' (known: {options}, diff)", name)
        args = [self.build(a) for a in node.args]
        if user is not None:
            if len(args) != len(user.args):
                raise self.fail(
                    f"'{name}' takes {len(user.args)} argument(s), got {len(args)}", name
                )
            weights = {a: _tree_size(v, {}, {}) for a, v in zip(user.args, args, strict=True)}
            self.check_size(_tree_size(user.body, {}, weights))
            return user.apply(args)
        assert known is not None  # its arity is checked with the syntax
        result = known.build(*args)
        if result.is_number:
            if not result.is_finite:
                raise self.fail(f"'{name}' of these constants is undefined", name)
            self.numeric(result)
        return result

    def diff(self, node: ast.Call) -> sp.Expr:
        # The syntax check made sure of diff(expression, name[, integer order]).
        expr = self.build(node.args[0])
        var = self.build(node.args[1])
        if not isinstance(var, sp.Symbol):
            raise self.fail("the second argument of diff must be a variable name", "diff")
        order = node.args[2].value if len(node.args) == 3 else 1  # type: ignore[attr-defined]
        # One order at a time, each refused before sympy computes it when the derivative's
        # size (product and chain rules) would be large: diff(tanh(tanh(tanh(x))), x, 8)
        # would otherwise run for minutes.
        for _ in range(order):
            size = _derivative_size(expr, var, {}, {})
            if size > MAX_DERIVATIVE_SIZE:
                raise self.fail(f"the derivative would have about {size} nodes, more than the "
                                f"limit of {MAX_DERIVATIVE_SIZE}", "diff")
            expr = sp.diff(expr, var)
        return expr


def _tree_size(value: sp.Basic, seen: dict[sp.Basic, int], weights: dict[sp.Basic, int]
               ) -> int:
    """Nodes of ``value`` as a tree (as printed), computed on the DAG in linear time.

    ``weights`` gives the size of what a leaf will be replaced by (a function's arguments),
    so the size of a call is known before the call is inlined.
    """
    stack = [value]
    while stack:
        node = stack[-1]
        if node in seen:
            stack.pop()
            continue
        pending = [a for a in node.args if a not in seen]
        if pending:
            stack.extend(pending)
            continue
        stack.pop()
        own = weights.get(node, 1) if not node.args else 1
        seen[node] = min(own + sum(seen[a] for a in node.args), 10 * MAX_TREE_SIZE)
    return seen[value]


def _derivative_size(node: sp.Basic, var: sp.Symbol, sizes: dict[sp.Basic, int],
                     memo: dict[sp.Basic, int]) -> int:
    """An estimate (from above, roughly) of the tree size of d(node)/d(var).

    Sum rule: the terms' derivatives; product rule: each factor's derivative times all the
    other factors; chain rule (powers, functions): the outer derivative, about twice the
    node, times the inner derivatives. Computed on the DAG, capped, so it is fast.
    """
    cap = 10 * MAX_TREE_SIZE
    if node in memo:
        return memo[node]
    if not node.has(var):
        result = 1
    elif node == var:
        result = 1
    elif isinstance(node, sp.Add):
        result = 1 + sum(_derivative_size(a, var, sizes, memo) for a in node.args)
    elif isinstance(node, sp.Mul):
        total = sum(_tree_size(a, sizes, {}) for a in node.args)
        result = 1 + sum(2 + _derivative_size(a, var, sizes, memo) + total
                         - _tree_size(a, sizes, {}) for a in node.args if a.has(var))
    else:
        own = _tree_size(node, sizes, {})
        result = 4 + 2 * own + sum(own + _derivative_size(a, var, sizes, memo)
                                   for a in node.args if a.has(var))
    memo[node] = min(result, cap)
    return memo[node]
