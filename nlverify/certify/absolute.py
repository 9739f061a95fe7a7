"""Absolute-stability LMIs of a Lur'e loop (circle and Popov), solved with cvxpy and
Clarabel and re-verified in exact rationals.

For z = (ξ, p, w) every inequality is a quadratic form zᵀ L z ≤ 0 with L affine in the
decision variables: L = L₀ + Σₖ vₖ Lₖ, the Lₖ rational matrices built once here, so
cvxpy's program and the exact re-check read the same matrices. With
V = ξᵀPξ + 2 Σᵢ qᵢ ∫₀^{σᵢ} (φ̃ᵢ(s) − αᵢ s) ds (q = 0: the circle certificate):

* V' = 2ξᵀP ξ' + 2 Σ qᵢ (pᵢ − αᵢσᵢ) cᵢᵀξ', ξ' = Aξ + Bp + Ew;
* the sector, S-procedure with λᵢ ≥ 0: 2λᵢ(pᵢ − αᵢσᵢ)(βᵢσᵢ − pᵢ) ≥ 0;
* the disturbance box, μⱼ ≥ 0: μⱼ(bⱼ² − wⱼ²) ≥ 0;
* V ≤ V̄ = ξᵀ(P + Σ qᵢ(βᵢ − αᵢ) cᵢcᵢᵀ)ξ (the integrand lies in [0, (βᵢ − αᵢ)s]).

Ultimate bound: V' + εV̄ + λ-terms − Σ μⱼwⱼ² ⪯ 0 gives V' ≤ −εV + Σ μⱼbⱼ², so
V(t) − c ≤ (V(0) − c)e^{−εt} with c = Σ μⱼbⱼ²/ε; at w = 0, V' ≤ −εV. L2 gain:
V' + |ξ|² − γ²|w|² + λ-terms ⪯ 0 gives ∫|ξ|² ≤ γ²∫|w|² + V(ξ(0)). Without
disturbances: P ⪰ I and V' + λ-terms ⪯ −|z|², re-checked as ⪯ −|z|²/2 (global
exponential stability).
"""

from __future__ import annotations

import dataclasses
import time
from fractions import Fraction
from typing import Any

import numpy as np

from nlverify.certify import exact
from nlverify.certify.lure import LureForm
from nlverify.certify.solver import OPTIMAL, solve

Matrix = exact.RationalMatrix
_MARGINS = (1e-9, 1e-7, 1e-5, 1e-3)  # L ⪯ −δI, δ grown until the rounded solution passes
_EPSILONS = tuple(float(e) for e in np.geomspace(1e-3, 1e2, 11))


@dataclasses.dataclass(frozen=True)
class AbsoluteCertificate:
    """What one LMI proved (exactly re-checked), or why none was proved."""

    proved: bool
    reason: str
    P: Matrix | None = None
    q: tuple[Fraction, ...] = ()
    lam: tuple[Fraction, ...] = ()
    mu: tuple[Fraction, ...] = ()
    epsilon: Fraction = Fraction(0)
    level: Fraction | None = None  # c of {V <= c}; 0 without disturbances
    gain: float | None = None  # L2 gain from w to ξ, rounded up
    programs: int = 0
    solve_time_s: float = 0.0


@dataclasses.dataclass
class _Forms:
    """The constant matrices: L₀ and one Lₖ per decision variable, for one kind of LMI."""

    size: int
    constant: Matrix
    variables: dict[str, Matrix]  # "P:i:j", "q:i", "lam:i", "mu:j", "gamma2"
    epsilon: dict[str, Matrix]  # the part multiplied by ε (P and q only)
    P: dict[str, Matrix]  # P itself (n × n) of its entries "P:i:j"


def _zeros(rows: int, cols: int) -> Matrix:
    return [[Fraction(0)] * cols for _ in range(rows)]


def _sym(u: list[Fraction], v: list[Fraction]) -> Matrix:
    """uvᵀ + vuᵀ."""
    return [[a * b + a2 * b2 for b, b2 in zip(v, u, strict=True)]
            for a, a2 in zip(u, v, strict=True)]


def _unit(k: int, size: int) -> list[Fraction]:
    return [Fraction(int(i == k)) for i in range(size)]


def _forms(form: LureForm, popov: bool, kind: str) -> _Forms:
    """The matrices of the ultimate-bound (``bound``), gain (``gain``) or stability
    (``stable``) LMI."""
    n, m, r = len(form.names), len(form.channels), len(form.w_names)
    size = n + m + r
    F = [row_a + row_b + row_e for row_a, row_b, row_e in zip(form.A, form.B, form.E,
                                                                strict=True)]
    S = [list(ch.c) + [Fraction(0)] * m + list(ch.d) for ch in form.channels]
    variables: dict[str, Matrix] = {}
    epsilon: dict[str, Matrix] = {}
    P: dict[str, Matrix] = {}
    for i in range(n):
        for j in range(i, n):
            # P = Σ P_ij (e_i e_jᵀ + e_j e_iᵀ)/(1 + [i = j]): 2ξᵀP F z and ξᵀPξ
            scale = Fraction(1, 2) if i == j else Fraction(1)
            ei, ej = _unit(i, size), _unit(j, size)
            variables[f"P:{i}:{j}"] = exact.add((scale, _sym(ei, F[j])),
                                                (scale, _sym(ej, F[i])))
            epsilon[f"P:{i}:{j}"] = exact.add((scale, _sym(ei, ej)))
            P[f"P:{i}:{j}"] = exact.add((scale, _sym(_unit(i, n), _unit(j, n))))
    for i, ch in enumerate(form.channels):
        alpha, beta = ch.sector
        g = exact.add((Fraction(1), [_unit(n + i, size)]), (-alpha, [S[i]]))[0]
        if popov:
            cF = [sum((ch.c[k] * F[k][col] for k in range(n)), Fraction(0))
                  for col in range(size)]
            variables[f"q:{i}"] = _sym(g, cF)
            cx = list(ch.c) + [Fraction(0)] * (m + r)
            epsilon[f"q:{i}"] = exact.add(((beta - alpha) / 2, _sym(cx, cx)))
        h = exact.add((beta, [S[i]]), (Fraction(-1), [_unit(n + i, size)]))[0]
        variables[f"lam:{i}"] = _sym(g, h)
    constant = _zeros(size, size)
    if kind == "bound":
        for j in range(r):
            e = _unit(n + m + j, size)
            variables[f"mu:{j}"] = exact.add((Fraction(-1, 2), _sym(e, e)))
    elif kind == "gain":
        total = _zeros(size, size)
        for j in range(r):
            e = _unit(n + m + j, size)
            total = exact.add((Fraction(1), total), (Fraction(-1, 2), _sym(e, e)))
        variables["gamma2"] = total
        for i in range(n):
            constant[i][i] = Fraction(1)
    if kind != "bound":
        epsilon = {}
    return _Forms(size, constant, variables, epsilon, P)


def _value(forms: _Forms, values: dict[str, Fraction], eps: Fraction) -> Matrix:
    terms = [(Fraction(1), forms.constant)]
    terms += [(values[k], a) for k, a in forms.variables.items()]
    terms += [(eps * values[k], a) for k, a in forms.epsilon.items()]
    return exact.add(*terms)


class _Program:
    """The cvxpy program of one LMI kind: the decision variables one vector v, L and P
    linear maps of it; ε and the margin δ Parameters, so a sweep does not recompile."""

    def __init__(self, form: LureForm, forms: _Forms, kind: str) -> None:
        import cvxpy as cp

        n, size = len(form.names), forms.size
        self.keys = list(forms.variables)
        self.v = cp.Variable(len(self.keys))
        self.eps = cp.Parameter(nonneg=True)
        self.margin = cp.Parameter(nonneg=True)

        def linear(matrices: dict[str, Matrix], rows: int) -> Any:
            stacked = np.zeros((rows * rows, len(self.keys)))
            for k, key in enumerate(self.keys):
                if key in matrices:
                    stacked[:, k] = _float(matrices[key]).ravel()
            return cp.reshape(stacked @ self.v, (rows, rows), order="C")

        L = _float(forms.constant) + linear(forms.variables, size)
        if forms.epsilon:
            L = L + self.eps * linear(forms.epsilon, size)
        P = linear(forms.P, n)
        scalars = [k for k, key in enumerate(self.keys) if not key.startswith("P:")]
        constraints = [(L + L.T) / 2 << -self.margin * np.eye(size), (P + P.T) / 2 >> 0,
                       self.v[scalars] >= 0]
        objective: Any = cp.Minimize(0)
        if kind == "bound":
            # c = Σ μⱼbⱼ²/ε = 1, and sᵢ ≥ (P⁻¹)ᵢᵢ, the squared half-widths of {V̄ ≤ 1}
            b2 = np.array([float(b) ** 2 for b in form.w_bound])
            mu = [self.keys.index(f"mu:{j}") for j in range(len(b2))]
            constraints.append(b2 @ self.v[mu] == self.eps)
            s = cp.Variable(n)
            for i in range(n):
                e = np.zeros((n, 1))
                e[i] = 1.0
                corner = cp.reshape(s[i], (1, 1), order="C")
                constraints.append(cp.bmat([[(P + P.T) / 2, e], [e.T, corner]]) >> 0)
            objective = cp.Minimize(cp.sum(s))
        elif kind == "gain":
            objective = cp.Minimize(self.v[self.keys.index("gamma2")])
        else:
            constraints.append((P + P.T) / 2 >> np.eye(n))
        self.problem = cp.Problem(objective, constraints)

    def __call__(self, eps: float, margin: float) -> tuple[str, dict[str, float], float]:
        self.eps.value, self.margin.value = eps, margin
        status = solve(self.problem)
        if status != OPTIMAL:
            return status, {}, float("inf")
        values = dict(zip(self.keys, (float(x) for x in np.asarray(self.v.value)), strict=True))
        return status, values, float(self.problem.value)


def _float(a: Matrix) -> np.ndarray:
    return exact.to_float(a)


def _rechecked(form: LureForm, forms: _Forms, values: dict[str, float], eps: float,
               floor: Fraction = Fraction(0)
               ) -> tuple[dict[str, Fraction], Matrix, Fraction] | None:
    """The rounded values when −L ⪰ floor·I and P ≻ 0 hold exactly."""
    n = len(form.names)
    exact_values = {k: (exact.rational(v) if k.startswith("P:") else max(Fraction(0),
                        exact.rational(v))) for k, v in values.items()}
    if "gamma2" in exact_values:  # rounded up: a gain is an upper bound
        exact_values["gamma2"] = exact.rational(values["gamma2"] * (1 + 1e-9) + 1e-12)
    e = exact.rational(eps)
    L = _value(forms, exact_values, e)
    minus = [[-v - (floor if i == j else 0) for j, v in enumerate(row)]
             for i, row in enumerate(L)]
    if not exact.is_psd(minus):
        return None
    P = _zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            P[i][j] = P[j][i] = exact_values[f"P:{i}:{j}"]
    if not exact.is_psd(P, strict=True):
        return None
    return exact_values, P, e


def certify(form: LureForm, popov: bool) -> AbsoluteCertificate:
    """GAS and, with disturbances, the smallest ultimate bound over an ε grid and the L2
    gain; each re-checked exactly."""
    started = time.perf_counter()
    if popov and any(any(ch.d) for ch in form.channels):
        return AbsoluteCertificate(False, "a nonlinearity's argument depends on a disturbance: "
                                   "the Popov function integrates phi along C x only")
    if not form.w_names:
        return _stable(form, popov, started)
    bound = _bound(form, popov)
    if not bound.proved:
        return dataclasses.replace(bound, solve_time_s=time.perf_counter() - started)
    gain, programs = _gain(form, popov)
    return dataclasses.replace(bound, gain=gain, programs=bound.programs + programs,
                               solve_time_s=time.perf_counter() - started)


def _stable(form: LureForm, popov: bool, started: float) -> AbsoluteCertificate:
    forms = _forms(form, popov, "stable")
    status, values, _ = _Program(form, forms, "stable")(0.0, 1.0)
    if not values:
        return AbsoluteCertificate(False, f"the LMI is {status}", programs=1,
                                   solve_time_s=time.perf_counter() - started)
    checked = _rechecked(form, forms, values, 0.0, floor=Fraction(1, 2))
    if checked is None:
        return AbsoluteCertificate(False, "the LMI does not hold exactly for the rounded "
                                   "solution", programs=1,
                                   solve_time_s=time.perf_counter() - started)
    return _certificate(form, checked, Fraction(0), 1, started)


def _certificate(form: LureForm, checked: tuple[dict[str, Fraction], Matrix, Fraction],
                 level: Fraction, programs: int, started: float) -> AbsoluteCertificate:
    values, P, eps = checked
    pick = lambda prefix, count: tuple(values.get(f"{prefix}:{i}", Fraction(0))  # noqa: E731
                                       for i in range(count))
    return AbsoluteCertificate(True, "", P, pick("q", len(form.channels)),
                               pick("lam", len(form.channels)), pick("mu", len(form.w_names)),
                               eps, level, programs=programs,
                               solve_time_s=time.perf_counter() - started)


def _bound(form: LureForm, popov: bool) -> AbsoluteCertificate:
    """The ultimate bound: the ε of a grid (refined around the best) whose {V̄ ≤ 1} has
    the smallest box, then re-checked exactly, the margin δ grown as needed."""
    started = time.perf_counter()
    forms = _forms(form, popov, "bound")
    program = _Program(form, forms, "bound")
    tried: dict[float, tuple[str, float]] = {}
    for eps in _EPSILONS:
        status, _, objective = program(eps, _MARGINS[0])
        tried[eps] = (status, objective)
    best = min(tried, key=lambda e: tried[e][1])
    if not np.isfinite(tried[best][1]):
        statuses = sorted({status for status, _ in tried.values()})
        return AbsoluteCertificate(False, f"no epsilon in [{_EPSILONS[0]:g}, "
                                   f"{_EPSILONS[-1]:g}] gives a feasible LMI (solver status "
                                   f"{', '.join(statuses)})", programs=len(tried),
                                   solve_time_s=time.perf_counter() - started)
    for eps in best * np.geomspace(10 ** -0.5, 10 ** 0.5, 7):
        status, _, objective = program(float(eps), _MARGINS[0])
        tried[float(eps)] = (status, objective)
    best = min(tried, key=lambda e: tried[e][1])
    programs = len(tried)
    for margin in _MARGINS:
        status, values, _ = program(best, margin)
        programs += 1
        if not values:
            return AbsoluteCertificate(
                False, f"the LMI at epsilon = {best:.4g} is feasible only to the solver's "
                f"tolerance (with margin {margin:g} it is {status}), and its solution fails "
                "the exact re-check", programs=programs,
                solve_time_s=time.perf_counter() - started)
        checked = _rechecked(form, forms, values, best)
        if checked is not None:
            exact_values, _, e = checked
            level = sum((exact_values[f"mu:{j}"] * b * b
                         for j, b in enumerate(form.w_bound)), Fraction(0)) / e
            return _certificate(form, checked, level, programs, started)
    return AbsoluteCertificate(False, f"the LMI at epsilon = {best:.4g} does not hold exactly "
                               "for the rounded solution at any margin", programs=programs,
                               solve_time_s=time.perf_counter() - started)


def _gain(form: LureForm, popov: bool) -> tuple[float | None, int]:
    """The L2 gain from w to ξ, exactly re-checked (None: none found)."""
    forms = _forms(form, popov, "gain")
    program = _Program(form, forms, "gain")
    for k, margin in enumerate(_MARGINS):
        status, values, _ = program(0.0, margin)
        if not values:
            return None, k + 1
        checked = _rechecked(form, forms, values, 0.0)
        if checked is not None:
            return exact.sqrt_up(checked[0]["gamma2"]), k + 1
    return None, len(_MARGINS)
