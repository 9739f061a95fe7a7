"""Every "(proved)" of a design header is a bound that holds: the lower bounds of |β| and
of Δ's denominator against exact minima over the disturbance box (the ends and the real
roots of β' in d), on random β; and `nlverify design damping` prints no "(proved)" where
β vanishes in the box (the square of a range through 0), saying why instead."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from nlverify.design.bound import NoBound, lower_bound

Y, D = sp.symbols("y d", real=True)


def _spec(tmp_path: Path, beta: str, bound: str = "2.0") -> Path:
    path = tmp_path / "in.yaml"
    path.write_text("nlverify: 1\nname: beta\nplant:\n  states: {y: 0}\n  outputs: {y: y}\n"
                    f"  dynamics: {{y: \"({beta})*u + y\"}}\ncontroller: {{map: \"0\"}}\n"
                    f"disturbances: {{d: {{bound: {bound}}}}}\nreference: {{step: 1.0}}\n")
    return path


def _exact_min_abs(beta: sp.Expr, gamma: sp.Rational) -> sp.Expr:
    """min over |d| ≤ γ of |β(d)| for β a polynomial in d (exact: the ends and the real
    roots of β and β' inside)."""
    poly = sp.Poly(beta, D)
    points = [-gamma, gamma]
    for q in (poly, poly.diff(D)):
        if q.degree() > 0:
            points += [r for r in sp.real_roots(q) if -gamma <= r <= gamma]
    return min(abs(poly.eval(p)) for p in points)


def test_the_square_of_a_disturbed_sum_through_zero_is_not_proved(run_cli, tmp_path) -> None:
    # β = (c + d)², |d| ≤ 2, c = 1.99 < 2: β vanishes at d = −1.99 (and Δ is unbounded);
    # the endpoint rule made |c + d| ≥ c − 2 = −0.01 and its square "1/10000 > 0 (proved)"
    assert _exact_min_abs((sp.Rational(199, 100) + D) ** 2, sp.Integer(2)) == 0
    out = tmp_path / "out.yaml"
    code, stdout, err = run_cli("design", "damping", str(_spec(tmp_path, "(1.99 + d)**2")),
                                "-o", str(out))
    assert code == 2
    assert "(proved)" not in stdout + err and not out.exists()
    assert "contains 0" in err
    with pytest.raises(NoBound, match="contains 0"):
        lower_bound((sp.Rational(199, 100) + D) ** 2, {D: sp.Integer(2)})


def test_a_positive_beta_of_the_disturbance_is_proved_by_its_enclosure(run_cli,
                                                                       tmp_path) -> None:
    out = tmp_path / "out.yaml"
    code, stdout, err = run_cli("design", "damping", str(_spec(tmp_path, "2 + cos(d)")),
                                "-o", str(out))
    assert code == 0, err
    line = next(x for x in stdout.splitlines() if "(proved)" in x)
    lower = sp.Rational(line.split("≥ ")[1].split(" > 0")[0])
    assert 0 < lower <= 2 + sp.cos(2)  # the true minimum over |d| ≤ 2
    assert lower >= 2 + sp.cos(2) - sp.Rational(1, 10**5)


def test_a_header_without_proof_says_why(run_cli, tmp_path) -> None:
    # 2 + sign(y) never vanishes, but a β that jumps could change sign without vanishing:
    # only the samples show its sign, and the header says so and why
    out = tmp_path / "out.yaml"
    code, stdout, err = run_cli("design", "damping", str(_spec(tmp_path, "2 + sign(y)")),
                                "-o", str(out))
    assert code == 0, err
    assert "(proved)" not in out.read_text()
    assert "not proved: β jumps at sign(y) = 0" in out.read_text()


def test_bounded_functions_of_the_states_are_enclosed_by_their_ranges() -> None:
    # |3 + d tanh(y)| ≥ 3 − 2|tanh y| ≥ 1 for |d| ≤ 2: shown by enclosing |tanh| in [0, 1]
    bound = lower_bound(3 + D * sp.tanh(Y), {D: sp.Integer(2)})
    ys = np.linspace(-5, 5, 101)
    values = sp.lambdify(Y, bound, "numpy")(ys)
    assert np.all(values >= 1 - 1e-12)
    assert np.all(values <= 3 - 2 * np.abs(np.tanh(ys)) + 1e-12)
    with pytest.raises(NoBound):  # 2 + d sin(y) vanishes at sin(y) = 1, d = −2
        lower_bound(2 + D * sp.sin(Y), {D: sp.Integer(2)})


BETAS = (lambda c: (c + D) ** 2, lambda c: c + D ** 2, lambda c: (c + D) ** 3,
         lambda c: c + D, lambda c: (c + D) * (c + 2 + D), lambda c: c + Y ** 2 + D,
         lambda c: (c + D) ** 2 + Y ** 2, lambda c: (c + D) ** 2 * (1 + Y ** 2),
         lambda c: c + D * (c + D))


@settings(max_examples=150, deadline=None)
@given(template=st.sampled_from(BETAS), c=st.integers(-16, 16), gamma=st.integers(1, 12))
def test_every_lower_bound_holds_at_the_exact_minimum(template, c, gamma) -> None:
    c_value, g = sp.Rational(c, 4), sp.Rational(gamma, 4)
    beta = template(c_value)
    try:
        bound = lower_bound(beta, {D: g})
    except NoBound:
        return  # nothing claimed
    for y in [sp.Rational(k, 4) for k in range(-12, 13)]:
        claimed = bound.xreplace({Y: y})
        assert claimed > 0, (beta, bound, y)
        assert _exact_min_abs(beta.xreplace({Y: y}), g) >= claimed, (beta, g, bound, y)
