"""The syntax of the expression language: a whitelist of Python ``ast`` nodes, no sympy.

Spec text is never evaluated: ``ast.parse`` only builds a syntax tree (no code object is
made or run), and every node outside the whitelist is refused with the offending token.
This module does not import sympy, so the spec loader refuses a malformed expression
(attribute access, lambda, look-alike letters, deep nesting, wrong arity) in the time it
takes to read the file; what the names mean is checked when the expression is built
(:mod:`nlverify.expr.parse`).
"""

from __future__ import annotations

import ast
import re

from nlverify.errors import ExpressionError
from nlverify.expr.functions import KNOWN_FUNCTIONS

MAX_LENGTH = 2000
MAX_DEPTH = 60
MAX_DIFF_ORDER = 8
PARSE_FILENAME = "<nlverify-expression>"  # marks the AST-only parse for audit hooks

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_CHAIN_OPERATORS = (ast.Add, ast.Sub, ast.Mult, ast.Div)


def is_valid_identifier(name: str) -> bool:
    """ASCII identifiers only: look-alike letters from other scripts are refused."""
    return bool(_IDENTIFIER.match(name)) and not name.startswith("__")


def shorten(text: str) -> str:
    """``text`` cut to 60 characters for messages."""
    return text if len(text) <= 60 else text[:57] + "..."


def parse_tree(text: str) -> ast.expr:
    """The syntax tree of one expression, refused unless every node is whitelisted.

    Example: ``parse_tree("x2 + sat(k*x1)")`` returns the ``ast.BinOp``;
    ``parse_tree("x.real")`` raises :class:`ExpressionError` naming attribute access.
    """
    _precheck(text)
    text = text.strip()
    try:
        tree = ast.parse(text, filename=PARSE_FILENAME, mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(
            f"'{text}' is not a valid expression ({exc.msg})", expression=text
        ) from None
    except (RecursionError, MemoryError, ValueError):
        raise ExpressionError(f"'{shorten(text)}' is too deeply nested",
                              expression=text) from None
    _Whitelist(text).check(tree.body, 0)
    return tree.body


def chain(node: ast.BinOp) -> tuple[ast.expr, list[tuple[ast.operator, ast.expr]]]:
    """A left-associative run ``a + b - c * d ...`` as its head and (operator, operand) pairs.

    Walked iteratively: its length is bounded by MAX_LENGTH, not by the recursion limit,
    and it is not "nesting".
    """
    items: list[tuple[ast.operator, ast.expr]] = []
    head: ast.expr = node
    while isinstance(head, ast.BinOp) and not isinstance(head.op, ast.Pow):
        items.append((head.op, head.right))
        head = head.left
    items.reverse()
    return head, items


def expression_error(text: str, message: str, token: str) -> ExpressionError:
    """An error located in the expression ``text``, naming the offending ``token``."""
    return ExpressionError(f"in '{shorten(text)}': {message}", expression=text, token=token)


def _precheck(text: str) -> None:
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"expression of {len(text)} characters is longer than the limit of {MAX_LENGTH}",
            expression=shorten(text),
        )
    for ch in text:
        if ord(ch) > 127:
            raise ExpressionError(
                f"'{shorten(text)}' contains the non-ASCII character {ch!r} "
                f"(U+{ord(ch):04X}); names and operators must be plain ASCII",
                expression=text,
                token=ch,
            )
        if ord(ch) < 32 and ch not in " \t\n":
            raise ExpressionError(
                f"'{shorten(text)}' contains the control character U+{ord(ch):04X}",
                expression=text,
                token=ch,
            )
    depth = 0
    for ch in text:
        depth += ch in "([{"
        depth -= ch in ")]}"
        if depth > MAX_DEPTH:
            raise ExpressionError(
                f"'{shorten(text)}' nests parentheses deeper than {MAX_DEPTH}", expression=text
            )


class _Whitelist:
    """Walks a syntax tree and refuses the first node the language does not have."""

    def __init__(self, text: str) -> None:
        self.text = text

    def fail(self, message: str, token: str) -> ExpressionError:
        return expression_error(self.text, message, token)

    def check(self, node: ast.AST, depth: int) -> None:
        if depth > MAX_DEPTH:
            raise self.fail(f"nesting deeper than {MAX_DEPTH}", "")
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, int | float):
                raise self.fail(f"the literal {node.value!r} is not a number", repr(node.value))
        elif isinstance(node, ast.Name):
            self.name(node.id)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            self.check(node.operand, depth + 1)
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            self.check(node.left, depth + 1)
            self.check(node.right, depth + 1)
        elif isinstance(node, ast.BinOp):
            head, items = chain(node)
            self.check(head, depth + 1)
            for op, operand in items:
                if not isinstance(op, _CHAIN_OPERATORS):
                    raise self.fail(f"not allowed here: the operator {describe(op)}",
                                    describe(op))
                self.check(operand, depth + 1)
        elif isinstance(node, ast.Call):
            self.call(node, depth)
        else:
            raise self.fail(
                f"not allowed here: {describe(node)} (use numbers, names, + - * / ** and "
                "calls of known functions)",
                describe(node),
            )

    def name(self, name: str) -> None:
        if name.startswith("__"):
            raise self.fail(f"the name '{name}' is not allowed", name)

    def call(self, node: ast.Call, depth: int) -> None:
        if not isinstance(node.func, ast.Name):
            raise self.fail(f"calling {describe(node.func)} is not allowed",
                            describe(node.func))
        name = node.func.id
        self.name(name)
        if node.keywords:
            raise self.fail(f"keyword arguments in the call of '{name}' are not allowed", name)
        if name == "diff":
            self.diff(node)
        known = KNOWN_FUNCTIONS.get(name)
        if known is not None and (len(node.args) < known.min_args or (
                known.max_args is not None and len(node.args) > known.max_args)):
            want = (str(known.min_args) if known.max_args == known.min_args
                    else f"at least {known.min_args}")
            raise self.fail(f"'{name}' takes {want} argument(s), got {len(node.args)}", name)
        for arg in node.args:
            self.check(arg, depth + 1)

    def diff(self, node: ast.Call) -> None:
        if len(node.args) not in (2, 3):
            raise self.fail("diff takes (expression, variable[, order])", "diff")
        if not isinstance(node.args[1], ast.Name):
            raise self.fail("the second argument of diff must be a variable name", "diff")
        if len(node.args) == 3:
            order = node.args[2]
            if not (isinstance(order, ast.Constant) and type(order.value) is int and
                    1 <= order.value <= MAX_DIFF_ORDER):
                raise self.fail(f"the order of diff must be an integer from 1 to "
                                f"{MAX_DIFF_ORDER}", "diff")


def describe(node: ast.AST) -> str:
    """What a refused node is, in words (``ast.Attribute`` -> "attribute access")."""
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
