"""The Jacobian of a sampled loop's one-step map at its fixed point, enclosed in arb balls.

The sampled loop is the simulator's (:mod:`nlverify.model.discretize`): at t_k the
measurement ŷ_k = h(x_p(t_k)) is taken, the controller puts out u_k = h_c(x_c[k], ŷ_k) at
once and steps x_c (one euler / rk4 step of its ODE with ŷ_k held, or its zoh / tustin
discretization), and the plant x_p' = f(x_p, u) runs one period T = 1/rate_hz with u_k
held. Its state z = (x_p, x_c) obeys z[k+1] = S(z[k]) (w = 0; generated disturbances at 0).

At an equilibrium of the continuous loop (f(x_p*, u*) = 0, g(x_c*, ŷ*) = 0, u* its
output) z* is a fixed point of S for every method: the plant rests under the held u*,
every RK4 / Euler stage is g(z*) = 0, ZOH keeps the equilibrium, and scipy's bilinear map
sends A x* + B e = 0 to A_d x* + B_d e = x* with the same output. The Jacobian of S at z*
is then exactly the sampled map of the linearized blocks: the plant's flow along the
constant solution has the variational equation δx' = F δx + G δu, so its Jacobian is the
ZOH pair (Φ, Γ) = (e^{FT}, ∫₀ᵀ e^{Fs} ds G); every RK4 stage is evaluated at z*, so the
step's Jacobian is one RK4 step of the linearized controller. The blocks are sympy
Jacobians at z* (exact), enclosed with arb (:mod:`nlverify.expr.enclosure`); e^{FT} is
arb's rigorous matrix exponential of Van Loan's block matrix, the tustin map arb's
rigorous solve. Every entry of the assembled matrix is a ball that holds the true entry.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import flint
import numpy as np
import sympy as sp

from nlverify.certify import exact
from nlverify.certify.loop import CertLoop
from nlverify.expr.compile import as_expr
from nlverify.expr.enclosure import PREC, Interval, NoInterval, enclose
from nlverify.model.discretize import loop_map, ode_step
from nlverify.model.system import R, System

Balls = np.ndarray  # object array of flint.arb


@dataclasses.dataclass(frozen=True)
class SampledJacobian:
    """Mid-point and radius of the enclosure of the one-step map's Jacobian at z*, or why
    there is none. ``mid`` are doubles; every true entry lies within ``radius`` (exact
    rationals) of them."""

    names: tuple[str, ...]
    rate_hz: float
    method: str
    mid: np.ndarray | None = None
    radius: exact.RationalMatrix | None = None
    exact_fixed_point: bool = False  # z* is a fixed point of S in exact arithmetic
    linear: bool = False  # every block linear: S is linear, and the claim global
    reason: str = ""

    @property
    def label(self) -> str:
        return f"{self.rate_hz:g} Hz, controller by {self.method}, plant under ZOH"


def sampled_jacobian(system: System, cert_loop: CertLoop) -> SampledJacobian:
    """The enclosed Jacobian of the sampled loop at the continuous loop's equilibrium
    (see the module docstring), or the reason it cannot be formed."""
    assert system.sampling is not None
    rate, method = float(system.sampling.rate_hz), str(system.sampling.method)
    plant, ctrl = system.plant, system.controller
    names = (*plant.state_names, *ctrl.state_names)
    out = SampledJacobian(names, rate, method)
    if method in ("zoh", "tustin") and system.controller_lti is None:
        return dataclasses.replace(out, reason=(
            f"method '{method}' discretizes an LTI controller; the "
            f"'{system.controller_form}' controller is not one"))
    nominal = {s: sp.Integer(0) for c in system.channels for s in c.symbols}
    f = [as_expr(e).xreplace(nominal) for e in plant.dynamics]
    h = [as_expr(e).xreplace(nominal) for e in system.measured]
    if any(e.has(*system.u) for e in h):
        return dataclasses.replace(out, reason="the measured output depends on u directly")
    at_r = {R: system.reference}
    g = [as_expr(e).xreplace(at_r) for e in ctrl.dynamics]
    hc = [as_expr(e).xreplace(at_r) for e in ctrl.outputs]
    center = dict(zip(cert_loop.states, cert_loop.center, strict=True))
    point = {s: sp.Rational(center[s].numerator, center[s].denominator)
             for s in (*plant.states, *ctrl.states)}
    yhat = dict(zip(system.yhat, (e.xreplace(point) for e in h), strict=True))
    u = dict(zip(system.u, (e.xreplace(point).xreplace(yhat) for e in hc), strict=True))
    at = {**point, **yhat, **u}
    moving = {*plant.states, *ctrl.states, *system.yhat, *system.u}
    linear = not any(entry.free_symbols & moving for rows, wrt in (
        (f, (*plant.states, *system.u)), (h, plant.states), (g, (*ctrl.states, *system.yhat)),
        (hc, (*ctrl.states, *system.yhat))) if rows and wrt
        for entry in sp.Matrix(rows).jacobian(sp.Matrix(wrt)))
    residual = [sp.simplify(e.xreplace(at)) for e in (*f, *g)]
    try:
        with flint.ctx.workprec(PREC):
            blocks = [_jacobian(rows, wrt, at) for rows, wrt in (
                (f, plant.states), (f, system.u), (h, plant.states), (g, ctrl.states),
                (g, system.yhat), (hc, ctrl.states), (hc, system.yhat))]
            matrix = _assemble(blocks, Fraction(1) / exact.exact(rate), method)
            mid, radius = _mid_radius(matrix)
    except NoInterval as exc:
        return dataclasses.replace(out, reason=f"no enclosure of the Jacobian at z*: {exc}")
    if not np.isfinite(mid).all():
        return dataclasses.replace(out, reason="the Jacobian at z* is not finite")
    return dataclasses.replace(out, mid=mid, radius=radius, linear=linear,
                               exact_fixed_point=all(v == 0 for v in residual))


def _jacobian(rows: list[sp.Expr], wrt: tuple[sp.Symbol, ...], at: dict[sp.Symbol, sp.Expr]
              ) -> Balls:
    """∂rows/∂wrt at the point, as an object array of arb balls holding its entries."""
    out = np.zeros((len(rows), len(wrt)), dtype=object)
    for i, e in enumerate(rows):
        for j, s in enumerate(wrt):
            out[i, j] = enclose(sp.diff(e, s).xreplace(at), {}).ball()
    return out


def _assemble(blocks: list[Balls], period: Fraction, method: str) -> Balls:
    """Φ_cl of the linearized blocks (F, G, H, K, L, Cc, Dc): plant x' = Fx + Gu, ŷ = Hx;
    controller x_c' = K x_c + L ŷ, u = Cc x_c + Dc ŷ, discretized by ``method``."""
    F, G, H, K, L, Cc, Dc = blocks
    T = flint.arb(flint.fmpq(period.numerator, period.denominator))
    Phi, Gamma = _zoh(F, G, T)
    if method in ("euler", "rk4"):
        Ad, Bd = ode_step(K, L, T, method)
        Cd, Dd = Cc, Dc
    elif method == "zoh":
        (Ad, Bd), Cd, Dd = _zoh(K, L, T), Cc, Dc
    else:
        Ad, Bd, Cd, Dd = _bilinear(K, L, Cc, Dc, T)
    return loop_map(Phi, Gamma, H, Ad, Bd, Cd, Dd)


def _zoh(A: Balls, B: Balls, T: flint.arb) -> tuple[Balls, Balls]:
    """(e^{AT}, ∫₀ᵀ e^{As} ds B): Van Loan's block exponential, by arb (rigorous)."""
    n, m = B.shape
    if n == 0:
        return A, B
    block = np.zeros((n + m, n + m), dtype=object)
    block[:n, :n], block[:n, n:] = A * T, B * T
    E = _array(_arb_mat(block).exp())
    return E[:n, :n], E[:n, n:]


def _bilinear(A: Balls, B: Balls, C: Balls, D: Balls, T: flint.arb
              ) -> tuple[Balls, Balls, Balls, Balls]:
    """scipy's bilinear (tustin) map, as the simulator's ``cont2discrete`` computes it,
    with arb's rigorous solves: A_d = M⁻¹(I + AT/2), B_d = M⁻¹BT, C_d = CM⁻¹,
    D_d = D + C B_d / 2, M = I − AT/2."""
    n = len(A)
    if n == 0:
        return A, B, C, D
    eye = np.eye(n, dtype=object)
    M = _arb_mat(eye - A * T / 2)
    Ad = _array(M.solve(_arb_mat(eye + A * T / 2)))
    Bd = _array(M.solve(_arb_mat(B * T)))
    Cd = _array(M.transpose().solve(_arb_mat(C.T))).T
    return Ad, Bd, Cd, D + C @ Bd / 2


def _arb_mat(a: Balls) -> flint.arb_mat:
    return flint.arb_mat([[flint.arb(v) for v in row] for row in a])


def _array(m: flint.arb_mat) -> Balls:
    out = np.empty((m.nrows(), m.ncols()), dtype=object)
    for i in range(m.nrows()):
        for j in range(m.ncols()):
            out[i, j] = m[i, j]
    return out


def _mid_radius(matrix: Balls) -> tuple[np.ndarray, exact.RationalMatrix]:
    """Doubles near the balls' centres and exact radii that reach every point of each
    ball from them (the rounding to doubles included)."""
    mid = np.zeros(matrix.shape)
    radius: exact.RationalMatrix = []
    for i, row in enumerate(matrix):
        radius.append([])
        for j, ball in enumerate(row):
            lo, hi = Interval.of_ball(flint.arb(ball), "an entry of the Jacobian").fractions
            mid[i, j] = float((lo + hi) / 2)
            c = Fraction(mid[i, j])
            radius[i].append(max(hi - c, c - lo))
    return mid, radius
