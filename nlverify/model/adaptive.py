"""The ``adaptive`` controller form: certainty equivalence with an estimate ψ̂ as state.

For a plant with y⁽ⁿ⁾ = u + g0(x) + G1(x) ψ (the report's class, Appendix A §2–3.3;
checked symbolically when the spec is built), the law is

    u = C(r − y) − g0(x) − W ψ̂,   W = G1(x),

so that y = T r + H(W e_ψ) with e_ψ = ψ − ψ̂, T = PC/(1 + PC), H = P/(1 + PC), P = 1/sⁿ.
The error e = y − T r is computed from an internal copy of the ideal loop (the chain
1/sⁿ under C). Update laws (all of them ψ̂' = γ τ, so γ = 0 freezes ψ̂):

- ``augmented_error`` (eq. 17–18): H E = h1 h2 with h1 strictly positive real; the filtered
  error e_f = E e, ζ = h2 W, η = e_f − h1(ζᵀψ̂) + h1 h2(W ψ̂) = h1(ζᵀ e_ψ), τ = ζ η;
- ``gradient``: ζ = H W, ε = e − ζᵀψ̂ + H(W ψ̂) = ζᵀ e_ψ (up to decaying initial
  terms), τ = ζ ε; ``normalized_gradient``: τ = ζ ε / (1 + ζᵀζ).

Projection onto a box [lo, hi] of ψ̂_i removes the outward part of τ_i on the box's faces,
written with sign, max and min (declared non-smooth in the function registry). A
fixed-step integration may overshoot a face by one step's update, then holds there.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from nlverify.errors import ModelError
from nlverify.expr.parse import Namespace, exact
from nlverify.model.linearize import linearize
from nlverify.model.lti import StateSpaceMatrices, rational_matrix
from nlverify.model.system import Block, ClosedLoop, R, System
from nlverify.spec.models import LTI, Adaptive, AdaptiveLaw, TransferFunction
from nlverify.spec.yamlsafe import Path

if TYPE_CHECKING:
    from nlverify.model.build import SpecContext
    from nlverify.model.controllers import BuiltController, _Parts

S = sp.Symbol("s")

# The signals of an adaptive loop, in ClosedLoop.signals: the estimate ψ̂ (its states),
# the true ψ (numbers once the parameters have values) and the regressor W = G1(x̂).
PSI_HAT, PSI, REGRESSOR = "psi_hat", "psi", "W"


@dataclasses.dataclass(frozen=True)
class _Tf:
    """A SISO transfer function num/den in s, exact rationals, common factors cancelled."""

    num: sp.Poly
    den: sp.Poly

    @staticmethod
    def of(num: sp.Expr, den: sp.Expr) -> _Tf:
        n, d = sp.cancel(sp.together(num / den)).as_numer_denom()
        n, d = sp.Poly(n, S, domain="QQ"), sp.Poly(d, S, domain="QQ")
        return _Tf(n.quo_ground(d.LC()), d.monic())

    @staticmethod
    def of_ss(m: StateSpaceMatrices) -> _Tf:
        A, B, C, D = (rational_matrix(a) for a in (m.A, m.B, m.C, m.D))
        n = A.shape[0]
        if n == 0:
            return _Tf.of(D[0, 0], sp.Integer(1))
        M = S * sp.eye(n) - A
        det = M.det(method="berkowitz")
        return _Tf.of((C * M.adjugate() * B)[0, 0] + D[0, 0] * det, det)

    def __mul__(self, other: _Tf) -> _Tf:
        return _Tf.of(self.num.as_expr() * other.num.as_expr(),
                      self.den.as_expr() * other.den.as_expr())

    def __truediv__(self, other: _Tf) -> _Tf:
        return _Tf.of(self.num.as_expr() * other.den.as_expr(),
                      self.den.as_expr() * other.num.as_expr())

    @property
    def relative_degree(self) -> int:
        return int(self.den.degree() - self.num.degree())

    def stable(self) -> bool:
        return _hurwitz(self.den)

    def lti(self) -> LTI:
        num = [float(c) for c in self.num.all_coeffs()]
        den = [float(c) for c in self.den.all_coeffs()]
        return LTI(tf=TransferFunction(num=num, den=den))

    def text(self) -> str:
        return f"({self.num.as_expr()})/({self.den.as_expr()})"


def _hurwitz(p: sp.Poly) -> bool:
    if p.degree() <= 0:
        return True
    roots = np.roots([float(c) for c in p.all_coeffs()])
    return bool(np.all(roots.real < 0))


def strictly_positive_real(h: _Tf) -> str | None:
    """None when h is strictly positive real and strictly proper with relative degree 1,
    else why not. Exact: stable poles and zeros, and Re h(jω) > 0 for every real ω (the
    even polynomial Re N(jω) D(−jω) has no real root and is positive at ω = 0)."""
    if h.relative_degree != 1:
        return f"its relative degree is {h.relative_degree}, not 1"
    if not h.stable():
        return "it has a pole with Re s >= 0"
    if not _hurwitz(h.num):
        return "it has a zero with Re s >= 0"
    w = sp.Symbol("w", real=True)
    product = sp.expand(h.num.as_expr().subs(S, sp.I * w) * h.den.as_expr().subs(S, -sp.I * w))
    real = sp.Poly(sp.re(product), w)
    if real.eval(0) <= 0 or real.LC() <= 0 or sp.real_roots(real):
        return "Re h1(jω) is not positive for every ω"
    return None


def build_adaptive(ctx: SpecContext, spec: Adaptive, plant: Block, u: tuple[sp.Symbol, ...],
                   base: Namespace, path: Path, parts: _Parts,
                   measured_symbols: tuple[sp.Symbol, ...]) -> BuiltController:
    """The adaptive controller block on the measured state x̂ (ŷ = x + u2)."""
    from nlverify.model.controllers import BuiltController

    if len(u) != 1 or len(plant.outputs) != 1:
        raise ctx.fail("adaptive needs a single-input single-output plant", path)
    xhat = measured_symbols
    at = dict(zip(plant.states, xhat, strict=True))
    ns_x = base.with_names({s.name: m for s, m in zip(plant.states, xhat, strict=True)})
    truths = _truths(ctx, spec, base, path)
    W = [ctx.expr(p.regressor, (*path, "psi", name, "regressor"), ns_x)
         for name, p in spec.psi.items()]
    g0 = ctx.expr(spec.g0, (*path, "g0"), ns_x)
    _check_class(ctx, plant, u[0], g0, W, truths, xhat, path)
    for name in spec.law.projection:
        if name not in spec.psi:
            raise ctx.fail(f"'{name}' is not an entry of psi (entries: {', '.join(spec.psi)})",
                           (*path, "law", "projection", name))
    gamma = _gamma(ctx, spec.law, base, (*path, "law", "gamma"))

    C = ctx.realize(spec.C, (*path, "C"))
    if C.n_inputs != 1 or C.n_outputs != 1:
        raise ctx.fail("C must be a SISO operator on r − y", (*path, "C"))
    n = len(plant.states)
    y = plant.outputs[0].xreplace(at)
    (v,) = parts.add_lti(ctx, C, [R - y], "xc")
    # the ideal loop ξ_m' = chain, ξ_m1 = T r: its output y_m, the error e = y − y_m
    xim = list(ctx.fresh_series("xim", n))
    (v_m,) = parts.add_lti(ctx, C, [R - xim[0]], "xcm")
    parts.states += xim
    parts.x0 += [0.0] * n
    parts.dynamics += [*xim[1:], v_m]
    e = y - xim[0]

    c_tf = _Tf.of_ss(C)
    chain = _Tf.of(sp.Integer(1), S ** n)
    H = _Tf.of(chain.num.as_expr() * c_tf.den.as_expr(),
               chain.den.as_expr() * c_tf.den.as_expr()
               + chain.num.as_expr() * c_tf.num.as_expr())
    if not H.stable():
        raise ctx.fail("C does not stabilize the chain 1/s^n: the ideal loop the estimate "
                       "is adapted against is unstable", (*path, "C"))
    psi_hat = [ctx.fresh(f"{name}_hat") for name in spec.psi]
    estimate = sum((w * p for w, p in zip(W, psi_hat, strict=True)), sp.Integer(0))
    law_path: Path = (*path, "law")
    if spec.law.kind == "augmented_error":
        h1, h2, E = _factors(ctx, spec.law, H, law_path)
        (e_f,) = _filter(ctx, parts, E, [e], law_path)
        zeta = _filter(ctx, parts, h2, W, law_path)
        inner = sum((z * p for z, p in zip(zeta, psi_hat, strict=True)), sp.Integer(0))
        (a,) = _filter(ctx, parts, h1, [inner], law_path)
        (b,) = _filter(ctx, parts, h1 * h2, [estimate], law_path)
        tau = [z * (e_f - a + b) for z in zeta]
    else:
        zeta = _filter(ctx, parts, H, W, law_path)
        inner = sum((z * p for z, p in zip(zeta, psi_hat, strict=True)), sp.Integer(0))
        (b,) = _filter(ctx, parts, H, [estimate], law_path)
        error = e - inner + b
        norm = (1 + sum((z ** 2 for z in zeta), sp.Integer(0))
                if spec.law.kind == "normalized_gradient" else sp.Integer(1))
        tau = [z * error / norm for z in zeta]
    updates = [_projected(gamma * t, p, spec.law.projection.get(name))
               for t, p, name in zip(tau, psi_hat, spec.psi, strict=True)]
    parts.states += psi_hat
    parts.x0 += [float(p.initial) for p in spec.psi.values()]
    parts.dynamics += updates
    law = v - g0 - estimate
    signals = {PSI_HAT: tuple(psi_hat), PSI: tuple(truths), REGRESSOR: tuple(W)}
    return BuiltController(parts.block([law]), xhat, plant.states, None, (), signals=signals)


def _truths(ctx: SpecContext, spec: Adaptive, base: Namespace, path: Path
            ) -> list[sp.Expr]:
    plant_parameters = {base.names[k] for k in ctx.loaded.spec.plant.parameters}
    known = ", ".join(ctx.loaded.spec.plant.parameters) or "none"
    truths = []
    for name, p in spec.psi.items():
        where: Path = (*path, "psi", name, "truth")
        truth = ctx.expr(p.truth, where, base)
        others = sorted(str(s) for s in truth.free_symbols - plant_parameters)
        if others:
            raise ctx.fail(f"'{others[0]}' is not a parameter of the plant (plant parameters: "
                           f"{known}): ψ is the plant's unknown parameter vector", where)
        if not truth.free_symbols:
            raise ctx.fail(f"the truth of '{name}' names no parameter of the plant (plant "
                           f"parameters: {known}): a known constant is not adapted; put it "
                           "in g0", where)
        truths.append(truth)
    return truths


def _gamma(ctx: SpecContext, law: AdaptiveLaw, base: Namespace, path: Path) -> sp.Expr:
    gamma = ctx.expr(law.gamma, path, base)
    if gamma.is_number and gamma < 0:
        raise ctx.fail(f"the adaptation gain gamma must be >= 0 (0 freezes ψ̂), got {gamma}",
                       path)
    return gamma


def _check_class(ctx: SpecContext, plant: Block, u: sp.Symbol, g0: sp.Expr,
                 W: list[sp.Expr], truths: list[sp.Expr], xhat: tuple[sp.Symbol, ...],
                 path: Path) -> None:
    """Refuse a plant that is not y⁽ⁿ⁾ = u + g0(x) + G1(x) ψ with the declared g0, G1, ψ."""
    free = set().union(*(f.free_symbols for f in plant.dynamics))
    exogenous = {s: sp.Integer(0) for s in free - set(plant.states) - {u}
                 if s.name not in ctx.loaded.spec.plant.parameters
                 and s.name not in ctx.loaded.spec.parameters and s.name != "t"}
    try:
        lin = linearize(plant.states, u, tuple(f.xreplace(exogenous) for f in plant.dynamics),
                        plant.outputs[0], ctx.fresh_prefix("xi", len(plant.states)))
    except ModelError as exc:
        raise ctx.fail(exc.message, path) from None
    if sp.simplify(lin.b - 1) != 0:
        raise ctx.fail(f"adaptive needs y^(n) = u + g0(x) + G1(x) psi; here the input enters "
                       f"as ({lin.b}) u", path)
    back = dict(zip(xhat, plant.states, strict=True))
    model = g0.xreplace(back) + sum((w.xreplace(back) * t for w, t in
                                     zip(W, truths, strict=True)), sp.Integer(0))
    if not _same(lin.a, model):
        raise ctx.fail("g0(x) + G1(x) psi is not the plant's y^(n) − u = "
                       f"{lin.a}", (*path, "psi"))


def _same(a: sp.Expr, b: sp.Expr) -> bool:
    """a ≡ b: exactly where sympy cancels the difference to 0, else at random points
    to a relative 1e-9 (sympy cannot always simplify a difference of tanh terms to 0)."""
    if sp.cancel(sp.together(sp.expand(a - b))) == 0:
        return True
    rng = np.random.default_rng(0)
    symbols = sorted((a - b).free_symbols, key=str)
    fa, fb = (sp.lambdify(symbols, e, "numpy") for e in (a, b))
    for _ in range(8):
        point = rng.uniform(0.2, 1.3, len(symbols)) * rng.choice([-1, 1], len(symbols))
        va, vb = float(fa(*point)), float(fb(*point))
        if not abs(va - vb) <= 1e-9 * (1 + abs(va) + abs(vb)):
            return False
    return True


def _factors(ctx: SpecContext, law: AdaptiveLaw, H: _Tf, path: Path
             ) -> tuple[_Tf, _Tf, _Tf]:
    """h1, h2 and the error filter E with h1 h2 = H E (E = 1 when h2 is not given)."""
    h1 = (_Tf.of(sp.Integer(1), S + 1) if law.h1 is None
          else _Tf.of_ss(ctx.realize(law.h1, (*path, "h1"))))
    why = strictly_positive_real(h1)
    if why is not None:
        raise ctx.fail(f"h1 = {h1.text()} must be strictly positive real and strictly "
                       f"proper: {why}", (*path, "h1"))
    if law.h2 is None:
        h2 = H / h1
        return h1, h2, _Tf.of(sp.Integer(1), sp.Integer(1))
    h2 = _Tf.of_ss(ctx.realize(law.h2, (*path, "h2")))
    if not h2.stable():
        raise ctx.fail(f"h2 = {h2.text()} must be stable", (*path, "h2"))
    E = h1 * h2 / H
    if E.relative_degree < 0 or not E.stable():
        raise ctx.fail(f"the error filter E = h1 h2 / H = {E.text()} (H = {H.text()}, the "
                       "operator from W e_psi to y − T r) must be proper and stable",
                       (*path, "h2"))
    return h1, h2, E


def _filter(ctx: SpecContext, parts: _Parts, h: _Tf, inputs: list[sp.Expr], path: Path
            ) -> list[sp.Expr]:
    """Each input through its own realization of h."""
    m = ctx.realize(h.lti(), path)
    return [parts.add_lti(ctx, m, [x], "xf")[0] for x in inputs]


def _projected(update: sp.Expr, estimate: sp.Symbol, box: list[float] | None) -> sp.Expr:
    if box is None:
        return update
    low, high = exact(box[0]), exact(box[1])
    at_high = (1 + sp.sign(estimate - high)) / 2  # 1 on and beyond the upper face
    at_low = (1 + sp.sign(low - estimate)) / 2
    return (update - sp.Max(update, 0) * at_high - sp.Min(update, 0) * at_low)


# ---------------------------------------------------------------- the checks' view

NOT_CERTIFIED = ("not applicable to an adaptive loop: its equilibria are not isolated (at "
                 "rest ψ̂ may sit anywhere W ψ̂ leaves y = r), and the update law's own "
                 "argument (η in L2) is no certificate of this tool; certify the frozen "
                 "design, the same spec with law.gamma 0 and psi.*.initial = the truth")
"""Why the lyapunov check does not apply to an adaptive loop (docs/verdicts.md)."""

NOT_INCREMENTAL = ("not applicable to an adaptive loop: ψ̂ integrates γ ζ η, so two inputs "
                   "a constant apart can drive the estimates apart without bound (no "
                   "incremental bound exists to find); analyse the frozen design, law.gamma "
                   "0, instead")
"""Why the incremental check does not apply to an adaptive loop."""

@dataclasses.dataclass(frozen=True)
class AdaptiveLoop:
    """Where ψ̂ sits in an adaptive loop's state, the true ψ, and its frozen twin."""

    names: tuple[str, ...]  # the entries of psi, as the spec names them
    indices: tuple[int, ...]
    truth: np.ndarray

    @staticmethod
    def of(system: System) -> AdaptiveLoop | None:
        loop = system.loop
        if PSI_HAT not in loop.signals:
            return None
        index = {s: i for i, s in enumerate(loop.states)}
        truth = np.array([float(v) for v in loop.signals[PSI]])
        states = loop.signals[PSI_HAT]
        names = tuple(s.name.rstrip("_").removesuffix("_hat") for s in states)
        return AdaptiveLoop(names, tuple(index[s] for s in states), truth)

    def frozen(self, system: System) -> System:
        """The frozen design: ψ̂' = 0 from ψ̂(0) = ψ (the exact cancellation)."""
        loop = system.loop
        rhs = list(loop.rhs)
        x0 = loop.x0.copy()
        for i, value in zip(self.indices, self.truth, strict=True):
            rhs[i] = sp.Integer(0)
            x0[i] = value
        frozen: ClosedLoop = dataclasses.replace(loop, rhs=tuple(rhs), x0=x0)
        return dataclasses.replace(system, loop=frozen)
