"""The centre of the certification loop without the root finder when x(0) is at rest.

When f(x(0), 0) is 0 in floating point, MINPACK's hybr ends where it starts, so
:func:`nlverify.certify.loop._at_rest` may answer for :func:`_root_found` (scipy's root
finder). The reference is ``_root_found`` itself (scipy's hybr), and hybr's own behaviour
(it does not move from a point where f is 0) is checked against scipy directly.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import root

from nlverify.certify.loop import _at_rest, _root_found
from nlverify.expr.compile import as_expr
from nlverify.model.build import build_system
from nlverify.model.system import System
from nlverify.spec.load import load_spec_file


def _system(tmp_path: Path, law: str, x0: str) -> System:
    """x' = u, u = law(y), y = x, from x(0) = x0 (a scalar or a list of two states)."""
    states = {"x": x0} if "," not in x0 else dict(zip(("x", "z"), x0.split(","), strict=True))
    dynamics = "{x: u}" if len(states) == 1 else "{x: u, z: \"x - z\"}"
    path = tmp_path / "rest.yaml"
    path.write_text("nlverify: 1\nname: rest\nplant:\n"
                    f"  states: {{{', '.join(f'{k}: {v}' for k, v in states.items())}}}\n"
                    f"  inputs: [u]\n  outputs: {{y: x}}\n  dynamics: {dynamics}\n"
                    f"controller: {{map: \"{law}\"}}\n")
    return build_system(load_spec_file(path))


def _nominal(system: System) -> list[sp.Expr]:
    zero = {w: sp.S.Zero for w in system.loop.w}
    return [as_expr(e).xreplace(zero) for e in system.loop.rhs]


@pytest.mark.parametrize("law, x0", [
    ("-y", "0"), ("-y**3", "0"), ("-(y - 0.5)", "0.5"), ("-y*(y - 1)*(y + 2)", "1"),
    ("-sat(y - 0.25)", "0.25"), ("max(-y, -2*y)", "0"), ("min(y, 0)*sign(y - 1)", "0"),
    ("-y", "0, 0"), ("-(y - 2)", "2, 2"), ("-y*abs(y + 3)", "0, 0"),
])
def test_at_rest_gives_what_the_root_finder_gives(tmp_path, law, x0):
    system = _system(tmp_path, law, x0)
    rhs = _nominal(system)
    start = np.asarray(system.loop.x0, dtype=float)
    zero = np.zeros(len(system.loop.w))
    assert (system.loop.f(0.0, start, zero) == 0).all()  # at rest (else the test says nothing)
    # hybr does not move from a point where f is 0 (what _at_rest relies on)
    assert np.array_equal(root(lambda x: system.loop.f(0.0, x, zero), start,
                               method="hybr").x, start)
    center = _at_rest(system, rhs)
    assert center is not None
    assert (center, True, True) == _root_found(system, rhs)


@pytest.mark.parametrize("law, x0, center", [
    # hybr's forward-difference Jacobian at 0.5 is 0: it has not converged, so the
    # switching points (0 of the min, 1 of the sign, both exact equilibria) are tried
    # before x(0); had it converged, x(0) = 0.5 would have come first
    ("min(y, 0)*sign(y - 1)", "0.5", 0),
    # converged at x(0) = 0, which comes before the switching point 1 (an equilibrium too)
    ("-y*sign(y - 1)", "0", 0),
])
def test_at_rest_leaves_a_split_decision_to_the_root_finder(tmp_path, law, x0, center):
    system = _system(tmp_path, law, x0)
    rhs = _nominal(system)
    assert _at_rest(system, rhs) is None
    assert _root_found(system, rhs) == ((Fraction(center),), True, True)


@pytest.mark.parametrize("law, x0", [("-(y - 1)", "0"), ("-(y - 0.1234567891)", "0.1234567891")])
def test_not_at_rest_or_not_exact_is_left_to_the_root_finder(tmp_path, law, x0):
    # x* = 1 from x(0) = 0; x(0) at rest in floats but its rational point (2^-40 grid) is
    # not an exact equilibrium: the root finder's float x* is the centre
    system = _system(tmp_path, law, x0)
    assert _at_rest(system, _nominal(system)) is None
