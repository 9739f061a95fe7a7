"""Truth oracles of the soundness harness, independent of the code under test.

Nothing here imports nlverify: each oracle recomputes the truth from the mathematics of the
drawn loop (sympy in exact rationals, scipy ``solve_ivp`` at rtol 1e-10) and either returns
the truth or says which claim it refutes. Each function's docstring states what a result
of it proves and with which tolerance.

Tolerances, once for all:

* ``REL`` = 1e-6: a claimed level, bound or rate is refuted only when the simulation or the
  exact value exceeds it by more than this relative amount (plus ``ABS`` = 1e-9); solve_ivp
  at rtol 1e-10, atol 1e-12 over the short horizons used here errs by orders less.
* Eigenvalues are exact (sympy roots of the characteristic polynomial with rational
  coefficients, evaluated to 30 digits); a real part is "positive" or "negative" only when
  its magnitude exceeds 1e-12 (it is then certainly so), otherwise zero.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from fractions import Fraction
from typing import Any

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

REL = 1e-6
ABS = 1e-9
RTOL = 1e-10
ATOL = 1e-12
ZERO = 1e-12


# --- exact eigenvalues ---------------------------------------------------------------------

def exact_matrix(rows: Sequence[Sequence[object]]) -> sp.Matrix:
    """A matrix of exact rationals (floats are taken as the binary numbers they are)."""
    return sp.Matrix([[sp.nsimplify(v, rational=True) if isinstance(v, float)
                       else sp.sympify(v) for v in row] for row in rows])


def eigenvalues(matrix: sp.Matrix) -> list[complex]:
    """Every eigenvalue (with multiplicity) of an exact matrix, to 30 digits.

    Proves: the roots of the exact characteristic polynomial; the error of the returned
    floats is far below ``ZERO``.
    """
    lam = sp.Symbol("lam")
    poly = sp.Poly(matrix.charpoly(lam).as_expr(), lam)
    out: list[complex] = []
    # irreducible factors over ℚ have simple roots, where nroots converges
    for factor, multiplicity in sp.factor_list(poly)[1]:
        factor = sp.Poly(factor, lam)
        if factor.degree() == 1:
            roots = [-factor.all_coeffs()[1] / factor.all_coeffs()[0]]
        else:
            roots = factor.nroots(n=30, maxsteps=500)
        out += [complex(r) for r in roots] * multiplicity
    return out


def abscissa(matrix: sp.Matrix) -> float:
    """The spectral abscissa max Re λ of an exact matrix (see :func:`eigenvalues`)."""
    return max(e.real for e in eigenvalues(matrix))


def sign_of(value: float) -> int:
    """-1, 0 or 1 with the dead band ``ZERO`` (a real part within it counts as zero)."""
    return 0 if abs(value) <= ZERO else (1 if value > 0 else -1)


def jacobian_at(rhs: Sequence[sp.Expr], states: Sequence[sp.Symbol],
                point: dict[sp.Symbol, object]) -> sp.Matrix:
    """∂f/∂x at a point, exactly (every symbol not in ``point`` is set to 0)."""
    jac = sp.Matrix(rhs).jacobian(sp.Matrix(states))
    subs = {s: sp.nsimplify(v, rational=True) if isinstance(v, float) else v
            for s, v in point.items()}
    others = {s: 0 for s in jac.free_symbols if s not in subs}
    return jac.xreplace(subs).xreplace(others).applyfunc(sp.nsimplify)


def linearization_refutes(verdict: str, spectral_abscissa: float,
                          claimed_rate: float | None) -> str | None:
    """Refute a linearization verdict at an exact equilibrium of a smooth loop.

    ``proved`` (exponential stability) is false unless every eigenvalue has Re < 0, and a
    claimed decay rate α of a quadratic V is false when α > −max Re λ (V' ≤ −2αV forces
    Re λ ≤ −α), beyond ``REL``; ``falsified`` (instability from the linearization) is false
    unless some eigenvalue has Re > 0. Returns why the verdict is false, or None.
    """
    s = sign_of(spectral_abscissa)
    if verdict == "proved":
        if s >= 0:
            return f"proved stable, but the exact spectral abscissa is {spectral_abscissa:.6g}"
        if claimed_rate is not None and claimed_rate > -spectral_abscissa * (1 + REL) + ABS:
            return (f"claimed decay rate {claimed_rate:.6g} exceeds −max Re λ = "
                    f"{-spectral_abscissa:.6g}")
    if verdict == "falsified" and s <= 0:
        return f"falsified, but the exact spectral abscissa is {spectral_abscissa:.6g} <= 0"
    return None


# --- homogeneous piecewise-linear (kink) loops ---------------------------------------------

@dataclasses.dataclass(frozen=True)
class SwitchedTruth:
    """The stability of a homogeneous piecewise-linear loop x' = f(x) (f(λx) = λf(x), λ > 0)
    judged by simulation from unit starts: ``largest`` is max |x(T)|, ``stable`` True
    (every start shrank below ``STABLE_BELOW``), False (one grew past ``UNSTABLE_ABOVE`` or
    escaped) or None (neither: undecided, nothing is judged)."""

    largest: float
    stable: bool | None

    @property
    def exponent(self) -> float:
        return math.log(max(self.largest, 1e-300))


STABLE_BELOW = 1e-2
UNSTABLE_ABOVE = 1e2


def switched_truth(f: Callable[[np.ndarray], np.ndarray], n: int, *, horizon: float = 20.0,
                   starts: int = 16, seed: int = 0) -> SwitchedTruth:
    """Stability of a homogeneous, continuous, piecewise-linear loop from simulations.

    For such f the solution from λx₀ is λ times that from x₀, so local = global and unit
    starts (dense on the circle for n = 2, the axes and random directions for n = 3) see
    every behaviour. Proves: ``stable = False`` exhibits a solution growing from |x₀| = 1
    past 100 by T = 20 (a real counterexample to stability); ``stable = True`` (every
    start below 0.01 at T) is strong evidence, used only to refute ``falsified``. The gap
    of 10⁴ between the two thresholds leaves room for transient growth of stable,
    non-normal pieces; the integration error (rtol 1e-10) is negligible against it.
    """
    rng = np.random.default_rng(seed)
    if n == 1:
        dirs = np.array([[1.0], [-1.0]])
    elif n == 2:
        angles = np.linspace(0, 2 * np.pi, starts, endpoint=False) + 0.1
        dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    else:
        dirs = np.vstack([np.eye(n), -np.eye(n), rng.standard_normal((starts - 2 * n, n))])
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)

    def escape(t: float, x: np.ndarray) -> float:
        return float(np.linalg.norm(x) - 1e4)

    escape.terminal = True  # type: ignore[attr-defined]
    largest = 0.0
    for d in dirs:
        sol = solve_ivp(lambda t, x: f(x), (0.0, horizon), d, rtol=RTOL, atol=ATOL,
                        events=escape)
        if sol.status == 1:
            return SwitchedTruth(math.inf, False)
        largest = max(largest, float(np.linalg.norm(sol.y[:, -1])))
        if largest > UNSTABLE_ABOVE:
            return SwitchedTruth(largest, False)
    return SwitchedTruth(largest, True if largest < STABLE_BELOW else None)


def quadratic_decay_refutes(f: Callable[[np.ndarray], np.ndarray], P: np.ndarray,
                            center: np.ndarray, rate: float, *, radius: float = 1.0,
                            horizon: float = 4.0, starts: int = 16, seed: int = 0
                            ) -> str | None:
    """Refute "V = ξᵀPξ decreases at rate α" (V(x(t)) ≤ V(x₀)e^{−2αt}) for a loop where
    the claim is global (linear, or homogeneous piecewise-linear about ``center``).

    Simulates from starts on the sphere of ``radius`` and returns the first time the claim
    is violated by more than ``REL`` (a real counterexample to the claimed rate), else None.
    """
    n = len(center)
    rng = np.random.default_rng(seed)
    dirs = np.vstack([np.eye(n), -np.eye(n), rng.standard_normal((starts, n))])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for d in dirs:
        x0 = center + radius * d
        sol = solve_ivp(lambda t, x: f(x), (0.0, horizon), x0, rtol=RTOL, atol=ATOL,
                        dense_output=True)
        ts = np.linspace(0, sol.t[-1], 200)
        xs = sol.sol(ts).T - center
        v = np.einsum("ij,jk,ik->i", xs, P, xs)
        bound = v[0] * np.exp(-2 * rate * ts)
        bad = np.nonzero(v > bound * (1 + REL) + ABS * v[0])[0]
        if len(bad):
            k = int(bad[0])
            return (f"from x0 = {x0.tolist()} V(t = {ts[k]:.3g}) = {v[k]:.6g} > "
                    f"V(0) e^(-2·{rate:.4g} t) = {bound[k]:.6g}")
    return None


# --- invariant and attracting sets under bounded disturbances ------------------------------

@dataclasses.dataclass(frozen=True)
class Loop:
    """x' = f(x, w) as numpy callables on batches (rows: points), with the disturbance
    box |w_i| ≤ bound_i."""

    f: Callable[[np.ndarray, np.ndarray], np.ndarray]  # (S, n), (S, m) -> (S, n)
    dfdw: Callable[[np.ndarray, np.ndarray], np.ndarray]  # -> (S, n, m)
    bound: np.ndarray

    @classmethod
    def from_sympy(cls, rhs: Sequence[sp.Expr], states: Sequence[sp.Symbol],
                   disturbances: Sequence[sp.Symbol], bound: Sequence[float]) -> Loop:
        x, w = list(states), list(disturbances)
        n, m = len(x), len(w)
        f = sp.lambdify([*x, *w], list(rhs), "numpy")
        jw = sp.Matrix(rhs).jacobian(sp.Matrix(w)) if w else None
        g = sp.lambdify([*x, *w], jw.tolist(), "numpy") if jw is not None else None

        def fb(X: np.ndarray, W: np.ndarray) -> np.ndarray:
            out = f(*X.T, *W.T)
            return np.column_stack([np.broadcast_to(np.asarray(v, float), X.shape[:1])
                                    for v in out])

        def gb(X: np.ndarray, W: np.ndarray) -> np.ndarray:
            if g is None:
                return np.zeros((X.shape[0], n, 0))
            rows = g(*X.T, *W.T)
            return np.stack([np.column_stack([np.broadcast_to(np.asarray(v, float),
                                                              X.shape[:1]) for v in row])
                             for row in rows], axis=1)

        return cls(fb, gb, np.asarray(bound, dtype=float).reshape(m))


def _segments(loop: Loop, X0: np.ndarray, choose: Callable[[np.ndarray], np.ndarray],
              horizon: float, hold: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """Integrate a batch of starts (rows of X0) together, w piecewise constant: chosen by
    ``choose(X)`` (rows) at each hold instant.

    Such a w is admissible (constant values inside the box), so any violation seen is a
    real counterexample. Returns the times, the states (T, S, n) and whether one escaped
    (|x| > 1e6).
    """
    S, n = X0.shape
    ts, xs = [0.0], [X0]
    X, t = X0.copy(), 0.0

    def escape(_t: float, y: np.ndarray) -> float:
        return float(np.max(np.abs(y)) - 1e6)

    escape.terminal = True  # type: ignore[attr-defined]
    while t < horizon - 1e-12:
        W = choose(X)
        sol = solve_ivp(lambda _t, y, W=W: loop.f(y.reshape(S, n), W).ravel(),
                        (t, min(t + hold, horizon)), X.ravel(), rtol=RTOL, atol=ATOL,
                        events=escape)
        ts.extend(sol.t[1:])
        xs.extend(sol.y[:, 1:].T.reshape(-1, S, n))
        X, t = sol.y[:, -1].reshape(S, n), float(sol.t[-1])
        if sol.status != 0:
            return np.array(ts), np.array(xs), True
    return np.array(ts), np.array(xs), False


def bang_bang(loop: Loop, P: np.ndarray, center: np.ndarray) -> Callable[[np.ndarray],
                                                                          np.ndarray]:
    """The disturbance that pushes V = ξᵀPξ up fastest: w_i = b_i sgn(∇V · ∂f/∂w_i)
    (the worst case exactly when f is affine in w), ∂f/∂w taken at w = 0."""
    def choose(X: np.ndarray) -> np.ndarray:
        grad = 2 * (X - center) @ P
        J = loop.dfdw(X, np.zeros((X.shape[0], len(loop.bound))))
        s = np.sign(np.einsum("si,sij->sj", grad, J))
        s[s == 0] = 1.0
        return loop.bound * s
    return choose


def _values(P: np.ndarray, center: np.ndarray, xs: np.ndarray) -> np.ndarray:
    xi = xs - center
    return np.einsum("...i,ij,...j->...", xi, P, xi)


def _level_starts(P: np.ndarray, center: np.ndarray, level: float, dirs: np.ndarray
                  ) -> list[np.ndarray]:
    out = []
    for d in dirs:
        q = float(d @ P @ d)
        if q > 0:
            out.append(center + math.sqrt(level / q) * d)
    return out


def _constant(w: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    return lambda X: np.tile(w, (len(X), 1))


def level_set_refutes(loop: Loop, P: np.ndarray, center: np.ndarray, level: float, *,
                      box: dict[int, tuple[float, float]] | None = None,
                      horizon: float = 3.0, hold: float = 0.1, seed: int = 0,
                      directions: int = 2) -> str | None:
    """Refute an ultimate-bound claim "{V ≤ c} is invariant and attracts, for every
    admissible w" (V = ξᵀPξ), and the box it implies for the states (``box``: state index
    → [lo, hi], claimed to contain {V ≤ c}).

    From x*, from points on {V = c} (the axes, P's eigenvectors, random directions) and
    on {V = 4c}, under the bang-bang disturbance (:func:`bang_bang`), and from x* under
    every constant vertex of the box, V − c must never increase while V ≥ c:
    V(t) ≤ max(V(0), c)·(1 + REL) + ABS·max(1, c). A start inside must stay in ``box``
    (within REL of its width). Proves: a returned violation is a solution under an
    admissible (piecewise constant) disturbance that breaks the claim.
    """
    n, m = len(center), len(loop.bound)
    rng = np.random.default_rng(seed)
    eig = np.linalg.eigh(P)[1].T
    dirs = np.vstack([np.eye(n), -np.eye(n), eig, -eig, rng.standard_normal((directions, n))])
    starts = [center.copy(), *_level_starts(P, center, level, dirs),
              *_level_starts(P, center, 4 * level, dirs[-directions - 2:])]
    X0 = np.array(starts)
    runs = [(X0, bang_bang(loop, P, center))]
    if m <= 3:
        for v in itertools.product((-1.0, 1.0), repeat=m):
            runs.append((center[None, :], _constant(loop.bound * np.array(v))))
    for X, choose in runs:
        ts, xs, escaped = _segments(loop, X, choose, horizon, hold)
        if escaped:
            return "from the claimed set a solution escapes (|x| > 1e6)"
        found = _level_violation(X, ts, xs, _values(P, center, xs), level, box or {})
        if found:
            return found
    return None


def _level_violation(X: np.ndarray, ts: np.ndarray, xs: np.ndarray, v: np.ndarray,
                     level: float, box: dict[int, tuple[float, float]]) -> str | None:
    """Along solutions xs (T, S, n) from X with V values v (T, S): V − c must never grow
    while V ≥ c, and starts inside V <= c must stay in ``box`` (index → [lo, hi])."""
    v0 = v[0]
    cap = np.maximum(v0, level) * (1 + REL) + ABS * max(1.0, level)
    bad = np.argwhere(v > cap[None, :])
    if len(bad):
        k, s = (int(i) for i in bad[0])
        return (f"from x0 = {X[s].tolist()} (V(0) = {v0[s]:.6g}, c = {level:.6g}) "
                f"V(t = {ts[k]:.3g}) = {v[k, s]:.6g} > max(V(0), c)")
    inside = v0 <= level
    for i, (lo, hi) in box.items():
        slack = REL * (hi - lo) + ABS
        xi = xs[:, inside, i]
        if xi.size and (xi.min() < lo - slack or xi.max() > hi + slack):
            return (f"a solution from inside V <= c reaches x{i + 1} in "
                    f"[{xi.min():.6g}, {xi.max():.6g}], outside the claimed "
                    f"[{lo:.6g}, {hi:.6g}]")
    return None


def region_of_attraction_refutes(loop: Loop, P: np.ndarray, center: np.ndarray,
                                 level: float, *, horizon: float = 6.0, seed: int = 0,
                                 directions: int = 6) -> str | None:
    """Refute "{V ≤ c} lies in the region of attraction of x*, V' < 0 there" (w = 0).

    From points on {V = c} (the axes, P's eigenvectors, random directions) V must not
    increase (V(t) ≤ V(0)·(1 + REL) + ABS) and must have decreased by T. Proves: a returned
    violation is a solution from the claimed set along which V grows or that escapes.
    """
    n, m = len(center), len(loop.bound)
    rng = np.random.default_rng(seed)
    eig = np.linalg.eigh(P)[1].T
    dirs = np.vstack([np.eye(n), -np.eye(n), eig, -eig, rng.standard_normal((directions, n))])
    X0 = np.array(_level_starts(P, center, level, dirs))
    ts, xs, escaped = _segments(loop, X0, lambda X: np.zeros((len(X), m)), horizon, horizon)
    if escaped:
        return "from V = c a solution escapes (|x| > 1e6)"
    v = _values(P, center, xs)
    bad = np.argwhere(v > level * (1 + REL) + ABS)
    if len(bad):
        k, s = (int(i) for i in bad[0])
        return (f"from x0 = {X0[s].tolist()} on V = c = {level:.6g}, V(t = {ts[k]:.3g}) = "
                f"{v[k, s]:.6g} > c")
    stuck = np.nonzero(v[-1] >= level * (1 - REL))[0]
    if len(stuck):
        return (f"from x0 = {X0[int(stuck[0])].tolist()} on V = c, V has not decreased "
                f"by T = {horizon}")
    return None


def robust_region_refutes(loop: Loop, P: np.ndarray, center: np.ndarray, outer: float,
                          inner: float, epsilon: float, *, horizon: float = 6.0,
                          hold: float = 0.05, seed: int = 0, directions: int = 4,
                          enter_by: float | None = None) -> str | None:
    """Refute a robust-region claim "V' ≤ −εV wherever c_in ≤ V ≤ c_out, for every
    admissible w" (V = ξᵀPξ): then along every solution from {V ≤ c_out},
    V(t) ≤ max(c_in, V(0)e^{−εt}).

    From points on {V = c_out} and on {V = c_in} (the axes, P's eigenvectors, random
    directions) under the bang-bang disturbance (:func:`bang_bang`) and every constant
    vertex of the box, that bound must hold within REL (plus ABS·max(1, c_out)). With
    ``enter_by``, every solution must also be in {V ≤ c_in} by that time: a claim of the
    certificate only when enter_by ≥ ln(c_out/c_in)/ε, otherwise the truth of a loop known
    to enter sooner. Proves: a returned violation is a solution under an admissible
    (piecewise constant) disturbance that breaks the claim.
    """
    n, m = len(center), len(loop.bound)
    rng = np.random.default_rng(seed)
    eig = np.linalg.eigh(P)[1].T
    dirs = np.vstack([np.eye(n), -np.eye(n), eig, -eig, rng.standard_normal((directions, n))])
    X0 = np.array([*_level_starts(P, center, outer, dirs),
                   *_level_starts(P, center, inner, dirs)])
    runs = [bang_bang(loop, P, center)]
    if m <= 2:
        runs += [_constant(loop.bound * np.array(v))
                 for v in itertools.product((-1.0, 1.0), repeat=m)]
    for choose in runs:
        ts, xs, escaped = _segments(loop, X0, choose, horizon, hold)
        if escaped:
            return "from the claimed set a solution escapes (|x| > 1e6)"
        v = _values(P, center, xs)  # (T, S)
        cap = np.maximum(inner, v[0][None, :] * np.exp(-epsilon * ts)[:, None])
        bad = np.argwhere(v > cap * (1 + REL) + ABS * max(1.0, outer))
        if len(bad):
            k, s = (int(i) for i in bad[0])
            return (f"from x0 = {X0[s].tolist()} (V(0) = {v[0, s]:.6g}, c_in = {inner:.6g}, "
                    f"c_out = {outer:.6g}) V(t = {ts[k]:.3g}) = {v[k, s]:.6g} > "
                    f"max(c_in, V(0) e^(-{epsilon:g} t)) = {cap[k, s]:.6g}")
        if enter_by is not None:
            late = ts >= enter_by
            out = np.nonzero(v[late].min(axis=0, initial=np.inf) > inner * (1 + REL))[0]
            if late.any() and len(out):
                return (f"from x0 = {X0[int(out[0])].tolist()} V has not entered "
                        f"V <= c_in = {inner:.6g} by t = {enter_by:g}")
    return None


def vdot_refutes(loop: Loop, P: np.ndarray, center: np.ndarray, level: float, *,
                 samples: int = 2000, seed: int = 0) -> str | None:
    """Refute "V' < 0 on {V ≤ c} except x*" (w = 0) by V' = 2ξᵀP f at random points of
    the set (radii 0.01 to 1 of its boundary). Proves: a returned point is one of the
    claimed set where V does not decrease."""
    n, m = len(center), len(loop.bound)
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((samples, n))
    scale = np.sqrt(level / np.einsum("ki,ij,kj->k", d, P, d)) * rng.uniform(0.01, 1, samples)
    xi = d * scale[:, None]
    with np.errstate(all="ignore"):
        f = loop.f(xi + center, np.zeros((samples, m)))
    vdot = 2 * np.einsum("ki,ij,kj->k", xi, P, f)
    bad = np.nonzero(~(vdot < ABS))[0]
    if len(bad):
        k = int(bad[0])
        return f"V' = {vdot[k]:.6g} >= 0 at x = {(xi[k] + center).tolist()} inside V <= c"
    return None


# --- polytopes of Jacobians ----------------------------------------------------------------

def _rational(value: sp.Expr) -> sp.Rational:
    """An entry as an exact rational: itself when rational, else its value to 40 digits
    (sin, exp of rationals), an error of 1e-40, far inside the ``ZERO`` dead band."""
    value = sp.sympify(value)
    return value if value.is_Rational else sp.Rational(str(sp.N(value, 40)))


def dense_points(box: dict[sp.Symbol, tuple[float, float]], per_axis: int) -> list[dict]:
    """A grid of ``per_axis`` points per variable (ends included), as exact rationals."""
    axes = []
    for s, (lo, hi) in box.items():
        a, b = Fraction(lo), Fraction(hi)
        axes.append([(s, sp.Rational(a + (b - a) * Fraction(k, per_axis - 1)))
                     for k in range(per_axis)])
    return [dict(p) for p in itertools.product(*axes)]


def polytope_refutes(jac: sp.Matrix, box: dict[sp.Symbol, tuple[float, float]],
                     P: np.ndarray | None, rate: float | None, *, per_axis: int = 9
                     ) -> str | None:
    """Refute a polytope claim "V = ξᵀPξ decreases at rate α along x' = J x for every J
    the box's variables give" (hence every such J is Hurwitz).

    At a dense grid of the box (and its midpoints), the exact Jacobian must have every
    eigenvalue with Re < 0 (exact, :func:`eigenvalues`), and JᵀP + PJ + 2αP must have no
    eigenvalue above REL·‖P‖ (floating point on exact J). Proves: a returned point is a
    Jacobian of the box for which the claim is false.
    """
    for point in dense_points(box, per_axis):
        j = jac.xreplace(point).applyfunc(_rational)
        a = abscissa(j)
        if sign_of(a) >= 0:
            where = {str(k): float(v) for k, v in point.items()}
            return f"at {where} the Jacobian has the eigenvalue real part {a:.6g} >= 0"
        if P is not None and rate is not None:
            jf = np.array(j.evalf(), dtype=float)
            m = jf.T @ P + P @ jf + 2 * rate * P
            top = float(np.linalg.eigvalsh((m + m.T) / 2).max())
            if top > REL * float(np.linalg.norm(P, 2)):
                where = {str(k): float(v) for k, v in point.items()}
                return (f"at {where} J'P + PJ + 2·{rate:.4g}·P has the eigenvalue "
                        f"{top:.6g} > 0: V does not decrease at the claimed rate")
    return None


# --- scalar maps ---------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class MapTruth:
    """Incremental stability of a scalar map F: sup_u |F(u + v) − F(u)| over |v| ≤ δ is
    bounded in R. ``stable``; ``lipschitz`` = sup |F'| (inf when unbounded);
    ``spread`` = sup F − inf F (inf when unbounded); ``growth_order`` = k when ω grows
    like R^k (a polynomial of degree k + 1), else None."""

    stable: bool
    lipschitz: float
    spread: float
    growth_order: int | None


def _sup_inf_rational(g: sp.Expr, y: sp.Symbol) -> tuple[float, float]:
    """sup and inf over ℝ of a rational function g with no real pole (exact critical points
    and limits at ±∞)."""
    num, den = sp.fraction(sp.together(g))
    if sp.Poly(den, y).degree() > 0 and sp.real_roots(sp.Poly(den, y)):
        raise ValueError(f"{g} has a real pole")
    values = []
    for end in (sp.oo, -sp.oo):
        values.append(sp.limit(g, y, end))
    crit = sp.Poly(sp.numer(sp.together(sp.diff(g, y))), y)
    if crit.degree() > 0:
        for r in sp.real_roots(crit):
            values.append(g.subs(y, r))
    nums = [float(v) if v.is_finite else (math.inf if v == sp.oo else -math.inf)
            for v in (sp.sympify(v) for v in values)]
    return max(nums), min(nums)


def rational_map_truth(expr: sp.Expr, y: sp.Symbol) -> MapTruth:
    """The exact truth of a rational map with no real pole.

    F' bounded on ℝ ⇔ deg num ≤ deg den + 1 ⇔ F globally Lipschitz with sup |F'| computed
    from the real critical points of F' and its limits (sympy, exact, evaluated to float);
    otherwise F ~ c·y^(k+1) at infinity with k ≥ 1 and ω(δ, R) grows like R^k.
    """
    expr = sp.together(sp.sympify(expr))
    num, den = sp.fraction(expr)
    dn, dd = sp.Poly(num, y).degree(), sp.Poly(den, y).degree()
    if dn - dd >= 2:
        return MapTruth(False, math.inf, math.inf, dn - dd - 1)
    hi, lo = _sup_inf_rational(sp.diff(expr, y), y)
    lip = max(abs(hi), abs(lo))
    fhi, flo = _sup_inf_rational(expr, y)
    return MapTruth(True, lip, fhi - flo, None)


def piecewise_linear_truth(expr: sp.Expr, y: sp.Symbol, kinks: Sequence[float]) -> MapTruth:
    """The exact truth of a continuous piecewise-linear map with the given kinks: its
    slopes, exact at rational points between and beyond the kinks, give sup |F'|; it is
    globally Lipschitz hence incrementally stable; the spread is unbounded unless both
    outer slopes vanish (then it is the max minus the min over the kinks)."""
    ks = sorted(Fraction(k).limit_denominator(10**6) for k in kinks)
    probes = [ks[0] - 1] + [(a + b) / 2 for a, b in itertools.pairwise(ks)] + [ks[-1] + 1]
    d = sp.diff(expr, y)
    slopes = [d.xreplace({y: sp.Rational(p)}) for p in probes]
    slopes = [float(sp.nsimplify(s)) for s in slopes]
    lip = max(abs(s) for s in slopes)
    if slopes[0] == 0 and slopes[-1] == 0:
        vals = [float(expr.xreplace({y: sp.Rational(k)})) for k in ks]
        spread = max(vals) - min(vals)
    else:
        spread = math.inf
    return MapTruth(True, lip, spread, None)


def _number(value: object) -> float | None:
    """A metric as a float (the JSON form writes inf and nan as text)."""
    return None if value is None else float(value)  # type: ignore[arg-type]


def map_refutes(verdict: str, truth: MapTruth, metrics: dict[str, float]) -> str | None:
    """Refute an incremental verdict of a scalar map from its exact truth.

    ``proved`` is false when the map is not incrementally stable, or when the claimed
    Lipschitz constant or spread is below the exact one (by more than REL: the claimed
    φ(δ) = min(Lδ, spread) is then exceeded); ``falsified`` is false when the map is
    stable, and so is a claimed growth order other than the exact one.
    """
    if verdict == "proved":
        if not truth.stable:
            return "proved incrementally stable, but ω(δ, R) grows like R^" \
                   f"{truth.growth_order}"
        lip, spread = _number(metrics.get("lipschitz")), _number(metrics.get("spread"))
        if lip is not None and math.isfinite(lip) and lip < truth.lipschitz * (1 - REL):
            return f"claimed Lipschitz constant {lip:.6g} < sup |F'| = {truth.lipschitz:.6g}"
        if spread is not None and math.isfinite(spread) and spread < truth.spread * (1 - REL):
            return f"claimed spread {spread:.6g} < sup F − inf F = {truth.spread:.6g}"
    if verdict == "falsified":
        if truth.stable:
            return (f"falsified, but F is globally Lipschitz (sup |F'| = "
                    f"{truth.lipschitz:.6g}): incrementally stable")
        order = _number(metrics.get("growth_order"))
        if order is not None and int(order) != truth.growth_order:
            return f"claimed growth order {order:g} != exact {truth.growth_order}"
    return None


# --- LTI loops -----------------------------------------------------------------------------

def lti_poles(A: np.ndarray) -> np.ndarray:
    """Closed-loop poles of an LTI loop x' = A x (scipy/numpy eigenvalues; the draws keep
    every pole at least 1e-3 away from the imaginary axis, far beyond their error)."""
    return np.linalg.eigvals(np.asarray(A, dtype=float))


def montecarlo_refutes(verdict: str, poles: np.ndarray) -> str | None:
    """A stable LTI loop (every pole Re < 0) under bounded inputs has bounded solutions
    (its ℓ₁ gain is finite): a montecarlo ``falsified`` is then false."""
    if verdict == "falsified" and float(np.max(poles.real)) < 0:
        return (f"falsified (unbounded), but the LTI loop's poles {np.round(poles, 6)} are "
                "all stable: every solution under bounded inputs is bounded")
    return None


def poles_refutes(verdict: str, poles: np.ndarray) -> str | None:
    """The structure check's ``loop poles``: ``proved`` needs every Re < 0, ``falsified``
    some Re > 0 (the draws keep poles off the imaginary axis)."""
    top = float(np.max(poles.real))
    if verdict == "proved" and top >= 0:
        return f"poles proved stable, but max Re = {top:.6g}"
    if verdict == "falsified" and top < 0:
        return f"poles falsified, but max Re = {top:.6g} < 0"
    return None


def sampled_loop_radius(A: np.ndarray, B: np.ndarray, num: Sequence[float],
                        den: Sequence[float], rate: float, method: str) -> float:
    """The spectral radius of an LTI plant (y = x1) under the sampled controller num/den on
    e = r − y, by python-control: the plant by c2d zoh, the controller by c2d (zoh, tustin)
    or, for euler / rk4, by the classic stages applied to its state-space ODE with e
    held; negative feedback of the discrete series."""
    import control

    T = 1.0 / rate
    C = np.zeros((1, len(A)))
    C[0, 0] = 1.0
    plant = control.c2d(control.ss(A, B, C, [[0.0]]), T, "zoh")
    ctrl = control.ss(control.tf(list(num), list(den)))
    if method in ("zoh", "tustin"):
        discrete = control.c2d(ctrl, T, method)
    else:
        Ac, Bc = np.asarray(ctrl.A), np.asarray(ctrl.B)
        n = len(Ac)

        def step(x: np.ndarray, e: np.ndarray) -> np.ndarray:
            f = lambda z: Ac @ z + Bc @ e  # noqa: E731
            if method == "euler":
                return x + T * f(x)
            k1 = f(x)
            k2 = f(x + T / 2 * k1)
            k3 = f(x + T / 2 * k2)
            k4 = f(x + T * k3)
            return x + T / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        # the step is linear in (x, e): its columns are the images of the unit vectors
        Ad = np.column_stack([step(np.eye(n)[:, j], np.zeros(1)) for j in range(n)])
        Bd = step(np.zeros(n), np.ones(1)).reshape(n, 1)
        discrete = control.ss(Ad, Bd, ctrl.C, ctrl.D, T)
    loop = control.feedback(plant * discrete, 1)
    return float(np.max(np.abs(control.poles(loop))))


def sampled_refutes(verdict: str, radius: float, rho: float | None) -> str | None:
    """A sampled loop's linearization: ``proved`` needs the true spectral radius < 1 and a
    claimed contraction ρ per period at least it (AᵀPA ⪯ ρ²P forces |λ| ≤ ρ), beyond
    ``REL``; ``falsified`` needs it > 1."""
    if verdict == "proved":
        if radius >= 1:
            return f"proved stable, but the sampled loop's spectral radius is {radius:.9g}"
        if rho is not None and rho < radius * (1 - REL):
            return f"claimed contraction {rho:.9g} per period below the radius {radius:.9g}"
    if verdict == "falsified" and radius <= 1:
        return f"falsified, but the sampled loop's spectral radius is {radius:.9g} <= 1"
    return None


def sweep_point_refutes(verdict: str, radius: float, claimed: float | None) -> str | None:
    """A montecarlo sweep point of a sampled LTI loop: it may pass only where the true
    spectral radius is < 1, be ``falsified`` only where it is > 1 (a stable sampled LTI
    loop is bounded under bounded disturbances), and its ``spectral_radius`` metric must be
    the true one within ``REL``."""
    if claimed is None:
        return f"no spectral radius carried (true: {radius:.9g})"
    if abs(claimed - radius) > REL * max(1.0, radius):
        return f"spectral radius {claimed:.9g} carried, but it is {radius:.9g}"
    if verdict in ("proved", "no_counterexample") and radius >= 1:
        return f"{verdict}, but the sampled loop's spectral radius is {radius:.9g} >= 1"
    if verdict == "falsified" and radius <= 1:
        return f"falsified, but the sampled loop's spectral radius is {radius:.9g} <= 1"
    return None


# --- step-response requirements --------------------------------------------------------------

STEP_GRID = 200_001  # points of the oracle's step response on [0, 100]


def step_figures(num: Sequence[float], den: Sequence[float]) -> dict[str, float]:
    """The unit-step figures of the stable closed loop num/den by scipy.signal.step on a
    grid of spacing 5e-4 over [0, 100] (the draws' slowest pole decays past 1e-10 there):
    overshoot as a fraction of the final value num(0)/den(0), the 2 % settling time, the
    10–90 % rise time, and the steady-state error |1 − final value|."""
    import scipy.signal

    t = np.linspace(0.0, 100.0, STEP_GRID)
    _, y = scipy.signal.step((list(num), list(den)), T=t)
    final = float(num[-1]) / float(den[-1])
    outside = np.nonzero(np.abs(y - final) > 0.02 * abs(final))[0]
    return {"overshoot": max(float(y.max()) / final - 1.0, 0.0),
            "settling_time": float(t[outside[-1] + 1]) if len(outside) else 0.0,
            "rise_time": float(t[np.argmax(y >= 0.9 * final)] - t[np.argmax(y >= 0.1 * final)]),
            "steady_state_error": abs(1.0 - final)}


def requirement_refutes(verdict: str, truth: float, limit: float) -> str | None:
    """A step-response requirement ``figure ≤ limit``: ``falsified`` needs the true figure
    above the limit, ``no_counterexample`` (nothing seen beyond it) needs it at most the
    limit within the oracle grid's resolution (1e-3 s and 1e-3 relative)."""
    if verdict == "falsified" and truth <= limit:
        return f"falsified, but the step response gives {truth:.6g} <= {limit:.6g}"
    if verdict == "no_counterexample" and truth > limit * (1 + 1e-3) + 1e-3:
        return f"no violation seen, but the step response gives {truth:.6g} > {limit:.6g}"
    return None


# --- design bounds -------------------------------------------------------------------------

def min_abs_over_interval(expr: sp.Expr, d: sp.Symbol, lo: float, hi: float) -> float:
    """min over d ∈ [lo, hi] of |expr(d)|, expr a polynomial in d with rational
    coefficients: exact (the ends, the real roots of expr and of expr', in the interval)."""
    poly = sp.Poly(sp.expand(expr), d)
    a, b = sp.nsimplify(lo, rational=True), sp.nsimplify(hi, rational=True)
    points = [a, b]
    for q in (poly, poly.diff(d)):
        if q.degree() > 0:
            points += [r for r in sp.real_roots(q) if a <= r <= b]
    return min(abs(float(poly.eval(p))) for p in points)


def lower_bound_refutes(beta: sp.Expr, lower: sp.Expr, states: Sequence[sp.Symbol],
                        d: sp.Symbol, box: tuple[float, float],
                        state_points: Sequence[Sequence[float]]) -> str | None:
    """Refute "|β(x, d)| ≥ L(x) > 0 for every admissible d (proved)": at each state point,
    the exact min over the d-interval of |β| (:func:`min_abs_over_interval`) must be at
    least L(x)·(1 − REL), and L(x) > 0. Proves: a returned point is a counterexample."""
    for pt in state_points:
        subs = {s: sp.nsimplify(v, rational=True) for s, v in zip(states, pt, strict=True)}
        low = float(sp.sympify(lower).xreplace(subs))
        if not low > 0:
            return f"the proved lower bound L = {low:.6g} is not positive at x = {list(pt)}"
        true = min_abs_over_interval(sp.sympify(beta).xreplace(subs), d, *box)
        if true < low * (1 - REL):
            return (f"at x = {list(pt)} min over |d| box of |β| = {true:.6g} < the proved "
                    f"lower bound {low:.6g}")
    return None


def leading_minors_positive(m: sp.Matrix) -> bool:
    """Sylvester's criterion in exact rationals: m (symmetric) is positive definite."""
    return all(m[:k, :k].det() > 0 for k in range(1, m.shape[0] + 1))


def lyapunov_design_refutes(A: Sequence[Sequence[float]], B: Sequence[Sequence[float]],
                            K: Sequence[Sequence[float]], P: Sequence[Sequence[float]]
                            ) -> str | None:
    """Refute the design header's "P positive definite" and "(A − BK)ᵀP + P(A − BK) + Q = 0
    with Q positive definite (exact minors)": both checked by exact leading minors of the
    printed (rounded) P and of Q = −((A − BK)ᵀP + P(A − BK)) computed in rationals from the
    printed K and P (their rounding, ~1e-12, is far inside the margins of Q ≈ I)."""
    a, b, k, p = (exact_matrix(m) for m in (A, B, K, P))
    closed = a - b * k
    if not leading_minors_positive((p + p.T) / 2):
        return f"the design's P = {P} is not positive definite"
    q = -(closed.T * p + p * closed)
    if not leading_minors_positive((q + q.T) / 2):
        return f"Q = -((A - BK)'P + P(A - BK)) = {q.evalf(6).tolist()} is not positive definite"
    return None


def contraction_refutes(jac: sp.Matrix, variables: Sequence[sp.Symbol],
                        box: Sequence[tuple[float, float]], P: np.ndarray, rate: float, *,
                        samples: int = 4000, seed: int = 0) -> str | None:
    """Refute a contraction claim "JᵀP + PJ ⪯ −2cP for every (x, w) of the box" (the box:
    the states' region and the disturbances' bounds, in the order of ``variables``).

    At every vertex of the box, its centre and ``samples`` uniform random points, the
    largest eigenvalue of JᵀP + PJ + 2cP (floating point; its error ~1e-15·‖P‖‖J‖) must not
    exceed REL·‖P‖·max(1, ‖J‖). Proves: a returned point is one where the claimed metric
    does not contract at the claimed rate.
    """
    f = sp.lambdify([list(variables)], jac.tolist(), "numpy")
    lo = np.array([a for a, _ in box], dtype=float)
    hi = np.array([b for _, b in box], dtype=float)
    rng = np.random.default_rng(seed)
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True)))) if len(box) <= 8 \
        else np.empty((0, len(box)))
    points = np.vstack([corners, (lo + hi)[None, :] / 2,
                        lo + (hi - lo) * rng.random((samples, len(box)))])
    scale = float(np.linalg.norm(P, 2))
    for pt in points:
        j = np.asarray(f(pt), dtype=float)
        m = j.T @ P + P @ j + 2 * rate * P
        top = float(np.linalg.eigvalsh((m + m.T) / 2).max())
        if top > REL * scale * max(1.0, float(np.linalg.norm(j, 2))):
            return (f"at {dict(zip([str(v) for v in variables], pt.tolist(), strict=True))} "
                    f"J'P + PJ + 2·{rate:.4g}·P has the eigenvalue {top:.6g} > 0")
    return None


# --- absolute stability: Lur'e loops ----------------------------------------------------------

def _on_level(V: Callable[[np.ndarray], float], level: float, dirs: np.ndarray
              ) -> list[np.ndarray]:
    """Points t·d with V(t·d) = level (bisection; V grows along rays from 0)."""
    out = []
    for d in dirs:
        hi = 1.0
        while V(hi * d) < level and hi < 1e8:
            hi *= 2
        lo = 0.0
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if V(mid * d) < level else (lo, mid)
        out.append(lo * d)
    return out


def hinf_lower(A: np.ndarray, E: np.ndarray) -> float:
    """max over a frequency grid of σ_max((jωI − A)⁻¹E): the H∞ norm from below (inf when
    A is not Hurwitz)."""
    if np.linalg.eigvals(A).real.max() >= 0:
        return math.inf
    n = len(A)
    return max(float(np.linalg.svd(np.linalg.solve(1j * w * np.eye(n) - A, E),
                                   compute_uv=False)[0])
               for w in np.concatenate([[0.0], np.logspace(-3, 3, 400)]))


def lure_refutes(A: np.ndarray, B: np.ndarray, C: np.ndarray, E: np.ndarray,
                 sector: tuple[float, float], bound: np.ndarray, phi: Callable[[np.ndarray],
                                                                               np.ndarray],
                 claim: dict[str, Any], *, circle: bool, seed: int = 0) -> str | None:
    """Refute a circle or Popov claim on x' = Ax + Bφ(Cx) + Ew (one channel, x* = 0, |w_j|
    ≤ b_j): ``claim`` holds P, the level c, q (Popov), the channel's c (the tool's σ, ±
    the truth's, φ odd), the gain and the box.

    * Every linear φ = kσ, k in the sector, is in the claim: A + kBC must be Hurwitz
      (an Aizerman-type counterexample otherwise), and its H∞ norm from w to x (frequency
      sweep, a lower bound of the true gain) at most the claimed L2 gain.
    * On {V = c} (c > 0), V' ≤ 0 for the worst admissible w (Σ b_j |∇V·E_j|) and, for the
      circle, the worst p in the sector (k = α or β), for the Popov claim the loop's φ;
      with c = 0 (no disturbance), V' < 0 at the sampled points.
    * From {V = c} and far outside it, under the bang-bang and the constant vertex
      disturbances (true φ), V(t) ≤ max(V(0), c) and starts inside stay in the box.
    """
    alpha, beta = sector
    b, c = B[:, 0], C[0]
    for k in np.linspace(alpha, beta, 41):
        top = float(np.linalg.eigvals(A + k * np.outer(b, c)).real.max())
        if top > 1e-9:
            return f"with phi = {k:.4g}*sigma (in the sector) A + kBC has an eigenvalue {top:.4g}"
    gain = claim.get("gain")
    if gain is not None and len(bound):
        lower = max(hinf_lower(A + k * np.outer(b, c), E) for k in np.linspace(alpha, beta, 11))
        if gain < lower * (1 - 1e-6):
            return f"claimed L2 gain {gain:.6g} < the H-infinity norm {lower:.6g} of a linear loop"
    if claim["P"] is None:  # the verdict without its evidence
        return None
    P, level, q = np.array(claim["P"]), float(claim["level"]), float(claim["q"])
    ctool = np.array(claim["c"])
    integral = claim["integral"]

    def V(x: np.ndarray) -> float:
        return float(x @ P @ x + 2 * q * integral(np.array([ctool @ x]))[0])

    def grad(x: np.ndarray) -> np.ndarray:
        return 2 * P @ x + 2 * q * phi(np.array([ctool @ x]))[0] * ctool

    n = len(A)
    rng = np.random.default_rng(seed)
    dirs = rng.standard_normal((200, n))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    points = _on_level(V, level, dirs) if level > 0 else list(dirs)
    for x in points:
        g, sigma = grad(x), float(c @ x)
        pushes = float(np.abs(g @ E) @ bound) if len(bound) else 0.0
        if circle:
            drift = max(float(g @ (A @ x + b * k * sigma)) for k in (alpha, beta))
        else:
            drift = float(g @ (A @ x + b * phi(np.array([sigma]))[0]))
        vdot = drift + pushes
        scale = float(np.abs(g).sum() * (np.abs(A @ x).sum() + np.abs(b).sum() * abs(sigma)
                                         + float(np.abs(E).sum() * bound.sum()) + 1e-300))
        if (vdot > REL * scale) if level > 0 else (vdot >= 0):
            return (f"at x = {x.tolist()} on V = {level:.6g} V' = {vdot:.6g} > 0 for "
                    "an admissible disturbance" + (" and slope" if circle else ""))
    if level <= 0:
        return None
    return _lure_simulation_refutes(A, b, c, E, bound, phi, V, P, level, claim["box"],
                                    points[:12])


def _lure_simulation_refutes(A: np.ndarray, b: np.ndarray, c: np.ndarray, E: np.ndarray,
                             bound: np.ndarray, phi: Callable[[np.ndarray], np.ndarray],
                             V: Callable[[np.ndarray], float], P: np.ndarray, level: float,
                             box: list[tuple[float, float]], starts: list[np.ndarray]
                             ) -> str | None:
    n = len(A)

    def f(X: np.ndarray, W: np.ndarray) -> np.ndarray:
        return X @ A.T + np.outer(phi(X @ c), b) + W @ E.T

    def dfdw(X: np.ndarray, W: np.ndarray) -> np.ndarray:
        return np.broadcast_to(E, (len(X), *E.shape))

    loop = Loop(f, dfdw, bound)
    X0 = np.array(starts + [4 * x for x in starts[:4]])
    choices = [bang_bang(loop, P, np.zeros(n))]
    choices += [_constant(bound * np.array(v)) for v in
                itertools.product((-1.0, 1.0), repeat=len(bound))][:4]
    for choose in choices:
        ts, xs, escaped = _segments(loop, X0, choose, 4.0, 0.1)
        if escaped:
            return "a solution escapes (|x| > 1e6)"
        v = np.array([[V(x) for x in row] for row in xs])
        found = _level_violation(X0, ts, xs, v, level, dict(enumerate(box)))
        if found:
            return found
    return None


# --- harmonic reductions -----------------------------------------------------------------

def pi_decay(a: float, k: float, ki: float) -> float:
    """The slowest decay rate of the loop 1/(s + a) under k + ki/s: min −Re of the roots
    of s² + (a + k) s + ki."""
    return float(-np.max(np.roots([1.0, a + k, ki]).real))


def sensitivity_reduction(a: float, design: tuple[float, float],
                          baseline: tuple[float, float], f0: float, count: int
                          ) -> list[float]:
    """20 log10 |S_base(jω)| / |S(jω)| at ω = 2π k f0, k = 1 … count, S = 1/(1 + CP) with
    P = 1/(s + a) and C = k + ki/s (python-control)."""
    import control

    s = control.tf("s")
    omega = 2 * np.pi * f0 * np.arange(1, count + 1)

    def gain(k: float, ki: float) -> np.ndarray:
        return np.abs((s * (s + a) / (s**2 + (a + k) * s + ki))(1j * omega))

    return [float(v) for v in 20 * np.log10(gain(*baseline) / gain(*design))]


def harmonics_refute(verdict: str, truth: list[float], limits: list[float]) -> str | None:
    """``min_reduction_db`` per harmonic: ``falsified`` needs a true reduction below its
    limit, ``no_counterexample`` every one at least its limit (within 0.01 dB)."""
    below = [k + 1 for k, (t, v) in enumerate(zip(truth, limits, strict=True)) if t < v]
    if verdict == "falsified" and not below:
        return f"falsified, but every true reduction {truth} is at least its limit {limits}"
    short = [k + 1 for k, (t, v) in enumerate(zip(truth, limits, strict=True))
             if t < v - 0.01]
    if verdict == "no_counterexample" and short:
        return (f"no_counterexample, but harmonic {short[0]} is reduced by "
                f"{truth[short[0] - 1]:.6g} dB < {limits[short[0] - 1]:.6g}")
    return None
