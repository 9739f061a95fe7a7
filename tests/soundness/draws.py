"""Hypothesis strategies that draw the harness's loops, each a :class:`Case` whose truth
is computed here, independently of nlverify (tests/soundness/oracles.py).

Every number in a spec is a multiple of 1/4 (or an exact small decimal in a bound), so the
binary value the tool reads is the rational the oracles use.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import sympy as sp
from hypothesis import assume
from hypothesis import strategies as st

from tests.soundness import oracles
from tests.soundness.cases import Case, _numeric, finite

QUARTERS = st.integers(-12, 12).map(lambda k: k / 4)
SMALL = st.integers(-4, 4).map(lambda k: k / 4)
BOUNDS = st.sampled_from([0.1, 0.25, 0.5, 1.0, 2.0])

_counter = itertools.count()


def _name(kind: str) -> str:
    return f"{kind}-{next(_counter)}"


def _num(v: float) -> str:
    return repr(float(v))


def _lin(c: list[float], names: list[str]) -> str:
    terms = [f"({_num(v)})*{x}" for v, x in zip(c, names, strict=True) if v != 0]
    return " + ".join(terms) or "0"


def _yaml_map(d: dict[str, str]) -> str:
    return "{" + ", ".join(f'{k}: "{v}"' for k, v in d.items()) + "}"


def _ode_spec(name: str, states: list[str], dynamics: dict[str, str], *, checks: str,
              disturbances: dict[str, float] | None = None,
              parameters: dict[str, float] | None = None, controller: str = '"0"') -> str:
    lines = ["nlverify: 1", f"name: {name}"]
    if parameters:
        lines.append("parameters: {" + ", ".join(f"{k}: {_num(v)}" for k, v in
                                                  parameters.items()) + "}")
    lines += ["plant:",
              "  states: {" + ", ".join(f"{s}: 0" for s in states) + "}",
              "  inputs: [u]",
              "  outputs: {y: x1}",
              f"  dynamics: {_yaml_map(dynamics)}",
              f"controller: {{map: {controller}}}"]
    if disturbances:
        lines.append("disturbances: {" + ", ".join(f"{k}: {{bound: {_num(b)}}}" for k, b in
                                                    disturbances.items()) + "}")
    lines.append(f"checks: {checks}")
    return "\n".join(lines) + "\n"


# --- class 1: kinks --------------------------------------------------------------------------

KINKS = ("max", "min", "abs", "sat", "relu")


def _kink_term(kind: str, c1: list[float], c2: list[float], names: list[str]
               ) -> tuple[str, str, list[list[float]]]:
    """(tool text, sympy text of the same function near x* = 0, the pieces' gradients)."""
    a, b = _lin(c1, names), _lin(c2, names)
    zero = [0.0] * len(c1)
    if kind == "max":
        return f"max({a}, {b})", f"Max({a}, {b})", [c1, c2]
    if kind == "min":
        return f"min({a}, {b})", f"Min({a}, {b})", [c1, c2]
    if kind == "abs":
        return f"abs({a})", f"Abs({a})", [c1, [-v for v in c1]]
    if kind == "sat":  # sat(z + 1) − 1 = min(z, 0) for |z| < 2, a kink at z = 0
        return f"(sat({a} + 1) - 1)", f"Min({a}, 0)", [c1, zero]
    return f"max({a}, 0)", f"Max({a}, 0)", [c1, zero]


@st.composite
def kink_cases(draw: st.DrawFn) -> Case:
    """x' = A₀x + Σ_k b_k g_k(x), each g_k a kink (max, min, abs, sat, relu) of linear
    functions through x* = 0, so the loop is homogeneous piecewise linear about x*."""
    n = draw(st.integers(1, 3))
    names = [f"x{i + 1}" for i in range(n)]
    vec = st.lists(QUARTERS, min_size=n, max_size=n)
    a0 = [draw(vec) for _ in range(n)]
    for i in range(n):  # a stable bias: about half the draws decay
        a0[i][i] = draw(st.sampled_from([-3.0, -2.0, -1.0, -0.5, 0.5]))
    count = draw(st.integers(1, 2))
    tool, truth = [_lin(row, names) for row in a0], [_lin(row, names) for row in a0]
    grads: list[tuple[list[float], list[list[float]]]] = []
    for _ in range(count):
        kind = draw(st.sampled_from(KINKS))
        c1, c2 = draw(vec), draw(vec)
        if all(v == 0 for v in c1):
            c1[0] = 1.0
        b = draw(st.lists(SMALL, min_size=n, max_size=n))
        text, sym, pieces = _kink_term(kind, c1, c2, names)
        grads.append((b, pieces))
        for i in range(n):
            if b[i]:
                tool[i] += f" + ({_num(b[i])})*{text}"
                truth[i] += f" + ({_num(b[i])})*{sym}"
    tool[0] += " + u"
    mats = []
    for choice in itertools.product(*[range(len(p)) for _, p in grads]):
        m = np.array(a0, dtype=float)
        for (b, pieces), k in zip(grads, choice, strict=True):
            m = m + np.outer(b, pieces[k])
        mats.append(m)
    abscissae = [round(oracles.abscissa(oracles.exact_matrix(m.tolist())), 9) for m in mats]
    data: dict[str, Any] = {"states": names, "rhs": truth}
    sw = oracles.switched_truth(_numeric(data), n)
    data.update({"stable": sw.stable, "exponent": finite(sw.exponent),
                 "piece_abscissae": abscissae})
    name = _name("kink")
    spec = _ode_spec(name, names, dict(zip(names, tool, strict=True)),
                     checks="{lyapunov: {certificates: [linearization]}}")
    return Case("kink", name, spec, data)


# --- polynomial loops with disturbance boxes -----------------------------------------------

@st.composite
def polynomial_cases(draw: st.DrawFn, piecewise: bool = False) -> Case:
    """x' = A x − k∘x³ + (a cross term) + (−x_i|x_i| or c|x_j|) + G d (+ x_i d_j), 1 to 3
    states, 0 to 2 disturbances in random boxes; x* = 0 is an exact equilibrium for d = 0.
    The |.| terms only with ``piecewise``. Certificates: linearization, ultimate bound,
    region of attraction and contraction on a random box of states."""
    n = draw(st.integers(1, 3))
    names = [f"x{i + 1}" for i in range(n)]
    m = draw(st.integers(0 if n > 1 else 1, 2))
    dist = [f"d{j + 1}" for j in range(m)]
    bounds = {d: draw(BOUNDS) for d in dist}
    rows = []
    for i in range(n):
        row = draw(st.lists(QUARTERS, min_size=n, max_size=n))
        row[i] = draw(st.sampled_from([-3.0, -2.0, -1.0, -0.5, 0.25]))
        rows.append(row)
    rhs = []
    kink = False
    for i, x in enumerate(names):
        terms = [_lin(rows[i], names)]
        k = draw(st.sampled_from([0.0, 0.5, 1.0, 2.0]))
        if k:
            terms.append(f"({_num(-k)})*{x}**3")
        if n > 1 and draw(st.booleans()):
            j = draw(st.integers(0, n - 1))
            terms.append(f"({_num(draw(QUARTERS))})*{x}*{names[j]}")
        # piecewise: |.| terms, smooth at x* or a kink there (the first equation always)
        pwl = draw(st.integers(0, 1 if i == 0 else 2)) if piecewise else 2
        if pwl == 0:
            terms.append(f"({_num(-draw(st.sampled_from([0.5, 1.0])))})*{x}*abs({x})")
        elif pwl == 1:
            j = draw(st.integers(0, n - 1))
            terms.append(f"({_num(draw(SMALL))})*abs({names[j]})")
            kink = True
        for d in dist:
            g = draw(st.sampled_from([0.0, 1.0, -1.0, 0.5]))
            if g:
                terms.append(f"({_num(g)})*{d}")
            if draw(st.integers(0, 4)) == 0:
                terms.append(f"(0.25)*{x}*{d}")
        rhs.append(" + ".join(terms))
    states, ds = oracles_symbols(names), oracles_symbols(dist)
    exprs = [sp.sympify(e, locals={s.name: s for s in [*states, *ds]}) for e in rhs]
    jac = oracles.jacobian_at(exprs, states, {s: 0 for s in [*states, *ds]})
    tool = list(rhs)
    tool[0] += " + u"
    r = draw(st.sampled_from([0.5, 1.0, 2.0]))
    region = ", ".join(f"{x}: [{-r}, {r}]" for x in names)
    name = _name("poly")
    spec = _ode_spec(name, names, dict(zip(names, tool, strict=True)), disturbances=bounds,
                     checks="{lyapunov: {certificates: [linearization, ultimate_bound, "
                            f"region_of_attraction, contraction], region: {{{region}}}}}}}")
    truth = {"states": names, "disturbances": dist, "bounds": [bounds[d] for d in dist],
             "rhs": [e.replace("abs(", "Abs(") for e in rhs],
             "abscissa": None if kink else float(oracles.abscissa(jac))}
    return Case("polynomial", name, spec, truth)


def oracles_symbols(names: list[str]) -> list[sp.Symbol]:
    return [sp.Symbol(n, real=True) for n in names]


def _damped_row(draw: st.DrawFn, i: int, names: list[str]) -> str:
    """Row i of A x: quarter couplings and a negative diagonal entry."""
    row = draw(st.lists(QUARTERS, min_size=len(names), max_size=len(names)))
    row[i] = draw(st.sampled_from([-3.0, -2.0, -1.0, -0.5]))
    return _lin(row, names)


@st.composite
def robust_cases(draw: st.DrawFn) -> Case:
    """x' = A x + k∘x³ (k ≥ 0: growing far out) + (a cross term, c|x_j|) + g d1, 1 or 2
    states, one disturbance in a small box: x* = 0 for d1 = 0, at most locally stable as
    soon as some k > 0, so no global ultimate bound. Certificate: robust_region."""
    n = draw(st.integers(1, 2))
    names = [f"x{i + 1}" for i in range(n)]
    rhs = []
    for i, x in enumerate(names):
        terms = [_damped_row(draw, i, names)]
        k = draw(st.sampled_from([0.0, 0.5, 1.0, 2.0]))
        if k:
            terms.append(f"({_num(k)})*{x}**3")
        if n > 1 and draw(st.booleans()):
            terms.append(f"({_num(draw(QUARTERS))})*{x}*{names[draw(st.integers(0, n - 1))]}")
        if draw(st.integers(0, 3)) == 0:  # a kink at x*: two polynomial pieces
            terms.append(f"({_num(draw(SMALL))})*abs({names[draw(st.integers(0, n - 1))]})")
        g = draw(st.sampled_from([1.0, -1.0, 0.5, 0.0]))
        if g:
            terms.append(f"({_num(g)})*d1")
        rhs.append(" + ".join(terms))
    bound = draw(st.sampled_from([0.05, 0.1, 0.25, 0.5]))
    tool = list(rhs)
    tool[0] += " + u"
    name = _name("robust")
    spec = _ode_spec(name, names, dict(zip(names, tool, strict=True)),
                     disturbances={"d1": bound},
                     checks="{lyapunov: {certificates: [robust_region]}}")
    return Case("robust", name, spec, {"states": names, "disturbances": ["d1"],
                                       "bounds": [bound],
                                       "rhs": [e.replace("abs(", "Abs(") for e in rhs]})


SMOOTH_TERMS = ("sin({x})", "tanh({x})", "atan({x})", "(exp({x}) - 1)", "{x}*cos({y})",
                "sin({x})*{y}")


@st.composite
def taylor_cases(draw: st.DrawFn) -> Case:
    """x' = A x − k∘x³ + a·sin(x_i) + b·tanh(x_j) ... (1 or 2 smooth non-polynomial terms
    per equation, each vanishing at 0), 1 or 2 states, no disturbance: x* = 0 is an exact
    equilibrium with rational Taylor coefficients. Certificate: region_of_attraction on a
    random box, through the loop's Taylor model there."""
    n = draw(st.integers(1, 2))
    names = [f"x{i + 1}" for i in range(n)]
    rhs = []
    for i, x in enumerate(names):
        terms = [_damped_row(draw, i, names)]
        k = draw(st.sampled_from([0.0, 0.5, 1.0]))
        if k:
            terms.append(f"({_num(-k)})*{x}**3")
        for _ in range(draw(st.integers(1, 2))):
            term = draw(st.sampled_from(SMOOTH_TERMS))
            a, b = (names[draw(st.integers(0, n - 1))] for _ in range(2))
            c = draw(QUARTERS.filter(lambda v: v != 0))
            terms.append(f"({_num(c)})*{term.format(x=a, y=b)}")
        rhs.append(" + ".join(terms))
    tool = list(rhs)
    tool[0] += " + u"
    r = draw(st.sampled_from([0.5, 1.0, 2.0, 4.0]))
    region = ", ".join(f"{x}: [{-r}, {r}]" for x in names)
    name = _name("taylor")
    spec = _ode_spec(name, names, dict(zip(names, tool, strict=True)),
                     checks="{lyapunov: {certificates: [region_of_attraction], "
                            f"region: {{{region}}}}}}}")
    return Case("taylor", name, spec, {"states": names, "disturbances": [], "bounds": [],
                                       "rhs": rhs})


# --- class 2: polytopes ----------------------------------------------------------------------

NON_AFFINE = ("(p**3 - p)", "p*q", "p**2", "q**2", "p")


@st.composite
def polytope_cases(draw: st.DrawFn) -> Case:
    """x' = A(p, q) x with entries a + k·(p³ − p, p·q, p², q², p): the Jacobian is not
    multi-affine in the box of (p, q) as soon as a non-affine term is drawn."""
    names = ["x1", "x2"]
    base = [[draw(st.sampled_from([-3.0, -2.0, -1.0])), draw(QUARTERS)],
            [draw(QUARTERS), draw(st.sampled_from([-3.0, -2.0, -1.0]))]]
    entries = [[_num(v) for v in row] for row in base]
    used = set()
    for _ in range(draw(st.integers(1, 3))):
        i, j = draw(st.integers(0, 1)), draw(st.integers(0, 1))
        term = draw(st.sampled_from(NON_AFFINE))
        k = draw(st.sampled_from([-4.0, -2.0, -1.0, 1.0, 2.0, 4.0]))
        entries[i][j] += f" + ({_num(k)})*{term}"
        used |= {"p"} | ({"q"} if "q" in term else set())
    box: dict[str, list[float]] = {}
    for v in sorted(used):
        lo = draw(st.sampled_from([-2.0, -1.5, -1.0, -0.5, 0.0]))
        hi = lo + draw(st.sampled_from([0.5, 1.0, 2.0, 3.0]))
        box[v] = [lo, hi]
    rhs = [f"({entries[i][0]})*x1 + ({entries[i][1]})*x2" for i in range(2)]
    tool = [rhs[0] + " + u", rhs[1]]
    boxes = ", ".join(f"{k}: [{_num(a)}, {_num(b)}]" for k, (a, b) in box.items())
    name = _name("polytope")
    spec = _ode_spec(name, names, dict(zip(names, tool, strict=True)),
                     parameters={k: (a + b) / 2 for k, (a, b) in box.items()},
                     checks=f"{{lyapunov: {{certificates: [polytope], polytope: "
                            f"{{parameters: {{{boxes}}}}}}}}}")
    return Case("polytope", name, spec, {"states": names, "rhs": rhs, "box": box,
                                         "per_axis": 9})


STATE_TERMS = ("sin(x2)", "x2/(2 + x1**2)", "abs(x1)", "x1*abs(x2)", "sin(x1)*x2",
               "x1**3")


@st.composite
def states_box_cases(draw: st.DrawFn) -> Case:
    """x' = A x + k·(sin, a division, abs, a polynomial term) with a box of states: the
    Jacobian varies over the box and is not polynomial for most terms."""
    names = ["x1", "x2"]
    base = [[draw(st.sampled_from([-3.0, -2.0, -1.0])), draw(QUARTERS)],
            [draw(QUARTERS), draw(st.sampled_from([-3.0, -2.0, -1.0]))]]
    rhs = [_lin(row, names) for row in base]
    for _ in range(draw(st.integers(1, 2))):
        i = draw(st.integers(0, 1))
        term = draw(st.sampled_from(STATE_TERMS))
        k = draw(st.sampled_from([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0]))
        rhs[i] += f" + ({_num(k)})*{term}"
    r = draw(st.sampled_from([0.5, 1.0, 2.0]))
    box = {"x1": [-r, r], "x2": [-r, r]}
    truth_rhs = [e.replace("abs(", "Abs(") for e in rhs]
    tool = [rhs[0] + " + u", rhs[1]]
    name = _name("statesbox")
    spec = _ode_spec(name, names, dict(zip(names, tool, strict=True)),
                     checks=f"{{lyapunov: {{certificates: [polytope], polytope: {{states: "
                            f"{{x1: [{-r}, {r}], x2: [{-r}, {r}]}}}}}}}}")
    return Case("states_box", name, spec, {"states": names, "rhs": truth_rhs, "box": box,
                                           "per_axis": 7})


# --- class 3: scalar maps --------------------------------------------------------------------

def _map_spec(name: str, F: str) -> str:
    return (f"nlverify: 1\nname: {name}\nplant:\n  class: L\n  output: [y]\n  M: identity\n"
            f"  P: {{tf: {{num: [1], den: [1, 1]}}}}\n  F: [\"{F}\"]\n"
            "controller: {undo: {C_P: {gain: 1}}}\n"
            "disturbances: {u1: {bound: 0.5}, u2: {bound: 0.5}}\n"
            "checks: {incremental: {maps: [F], samples: 200, refine: 2}}\n")


Y = sp.Symbol("y", real=True)


@st.composite
def map_cases(draw: st.DrawFn) -> Case:
    """Scalar maps F(y): rational maps with large constants (sup |F'| up to ~1e5),
    polynomials, piecewise-linear kinks, and kinks plus a polynomial."""
    family = draw(st.sampled_from(["rational", "rational", "slow", "polynomial", "kinks",
                                   "kinks+poly"]))
    ints = st.integers(-3, 3)
    if family == "rational":
        K = draw(st.sampled_from([1, 30, 1000, 20000, 100000]))
        num = [draw(ints) for _ in range(draw(st.integers(1, 5)))]
        if all(c == 0 for c in num):
            num[-1] = 1
        s = draw(st.sampled_from([1, 4, 100]))
        den = draw(st.sampled_from([f"({s} + y**2)", f"(1 + y**2/{s})**2", "(1 + y**4)",
                                    f"({s} + y**2)*(1 + y**2)"]))
        poly = " + ".join(f"({c})*y**{k}" for k, c in enumerate(num) if c) or "1"
        text = f"{K}*({poly})/{den}"
        truth = oracles.rational_map_truth(sp.sympify(text, locals={"y": Y}), Y)
    elif family == "slow":  # grows like R^k up to |y| ~ s, then Lipschitz: s near 1e4
        K = draw(st.sampled_from([1, 10, 1000]))
        s = draw(st.sampled_from([100, 1000, 10000, 30000]))
        text = draw(st.sampled_from([f"{K}*y**3/({s}**2 + y**2)",
                                     f"{K}*y**5/({s}**2 + y**2)**2",
                                     f"{K}*y**4/(({s}**2 + y**2)*(1 + y**2/{s}))"]))
        truth = oracles.rational_map_truth(sp.sympify(text, locals={"y": Y}), Y)
    elif family == "polynomial":
        coeffs = [draw(ints) for _ in range(draw(st.integers(2, 5)))]
        if all(c == 0 for c in coeffs[1:]):
            coeffs[1] = 1
        text = " + ".join(f"({c})*y**{k}" for k, c in enumerate(coeffs) if c)
        truth = oracles.rational_map_truth(sp.sympify(text, locals={"y": Y}), Y)
    else:
        terms, kinks, sym = [], [], []
        for _ in range(draw(st.integers(1, 3))):
            kind = draw(st.sampled_from(["abs", "max", "min", "sat"]))
            t = draw(st.sampled_from([-2.0, -0.5, 0.0, 1.0, 3.0]))
            c = draw(st.sampled_from([-5000, -3, -1, 1, 2, 400, 30000]))
            arg = f"(y - ({t}))"
            if kind == "abs":
                terms.append(f"{c}*abs{arg}")
                sym.append(f"{c}*Abs{arg}")
                kinks.append(t)
            elif kind == "max":
                terms.append(f"{c}*max({arg}, 0)")
                sym.append(f"{c}*Max({arg}, 0)")
                kinks.append(t)
            elif kind == "min":
                terms.append(f"{c}*min({arg}, 0)")
                sym.append(f"{c}*Min({arg}, 0)")
                kinks.append(t)
            else:
                terms.append(f"{c}*sat{arg}")
                sym.append(f"{c}*Min(Max({arg}, -1), 1)")
                kinks += [t - 1, t + 1]
        lin = draw(st.sampled_from([0, 1, -2]))
        text = " + ".join(terms) + (f" + ({lin})*y" if lin else "")
        expr = sp.sympify(" + ".join(sym) + (f" + ({lin})*y" if lin else ""),
                          locals={"y": Y})
        if family == "kinks+poly":
            deg = draw(st.integers(2, 3))
            text += f" + y**{deg}"
            truth = oracles.MapTruth(False, math.inf, math.inf, deg - 1)
        else:
            truth = oracles.piecewise_linear_truth(expr, Y, kinks)
    name = _name("map")
    data = {"F": text, "family": family, "stable": truth.stable,
            "lipschitz": finite(truth.lipschitz), "spread": finite(truth.spread),
            "growth_order": truth.growth_order}
    return Case("map", name, _map_spec(name, text), data)


# --- class 4: slow LTI loops in montecarlo ---------------------------------------------------

MONTECARLO = ("{structure: {}, montecarlo: {samples: 6, horizon: 20, families: [constant, "
              "vertex], adversarial: true, optimizer_iterations: 0, candidates: 4, "
              "keep_cases: 1STATE_BOUND}}")


@st.composite
def montecarlo_cases(draw: st.DrawFn) -> Case:
    """A stable LTI loop with a slow pole (−0.001 … −0.02) under a bounded u1: x1' =
    −s x1 + x2 (+ u), x2' = −a x2 + u, u = −k y + u1; for some draws a ``state_bound``
    below the steady state b/s, so that the slow transient reaches it after T (still
    bounded: the loop is stable)."""
    s = draw(st.sampled_from([0.001, 0.002, 0.005, 0.01, 0.02]))
    two = draw(st.booleans())
    k = draw(st.sampled_from([0.0, 0.0005, 0.001]))
    b = draw(st.sampled_from([0.5, 1.0, 2.0]))
    name = _name("mc")
    if two:
        a = draw(st.sampled_from([0.5, 1.0, 4.0]))
        dyn = {"x1": f"-{s}*x1 + x2", "x2": f"-{a}*x2 + u"}
        A = np.array([[-s, 1.0], [-k, -a]])
        states = ["x1", "x2"]
    else:
        dyn = {"x1": f"-{s}*x1 + u"}
        A = np.array([[-s - k]])
        states = ["x1"]
    low = draw(st.booleans())
    bound = f", state_bound: {_num(0.5 * b / s)}" if low else ""
    spec = _ode_spec(name, states, dyn, disturbances={"u1": b},
                     checks=MONTECARLO.replace("STATE_BOUND", bound), controller=f'"-{k}*y"')
    poles = oracles.lti_poles(A)
    return Case("montecarlo", name, spec,
                {"A": A.tolist(), "poles": [[float(p.real), float(p.imag)] for p in poles]})


# --- sampled controllers ----------------------------------------------------------------------

@st.composite
def sampled_cases(draw: st.DrawFn) -> Case:
    """A 1- or 2-state plant x' = A x + B u (+ q x1², which leaves the Jacobian at the
    origin unchanged) under a sampled first-order controller (b1 s + b0)/(s + a0) on
    r − y, r = 0, by zoh, tustin, euler or rk4 at 1 to 50 Hz (for euler and rk4 often as
    its ODE z' = −a0 z − y + c z², u = (b0 − a0 b1) z − b1 y, nonlinear but with that
    linearization); the truth is the sampled loop's spectral radius by python-control
    (oracles.sampled_loop_radius)."""
    two = draw(st.booleans())
    q = draw(st.sampled_from([0.0, 0.25, -0.5]))
    A, B, dyn = _sampled_plant(draw, two, q)
    num = [draw(st.integers(0, 8).map(lambda k: k / 4)), draw(st.integers(1, 12).map(
        lambda k: k / 4))]
    den = [1.0, draw(st.integers(1, 16).map(lambda k: k / 4))]
    rate = draw(st.sampled_from([1.0, 2.0, 5.0, 10.0, 50.0]))
    method = draw(st.sampled_from(["zoh", "tustin", "euler", "rk4"]))
    radius = oracles.sampled_loop_radius(A, B, num, den, rate, method)
    assume(abs(radius - 1) > 1e-6)  # the verdict on the unit circle itself is not judged
    name = _name("sampled")
    b1, b0, a0 = num[0], num[1], den[1]
    controller = f"tf: {{num: {num}, den: {den}}}"
    c = draw(st.sampled_from([0.0, 0.5, -1.0])) if method in ("euler", "rk4") else 0.0
    if c:  # the same transfer function as an ODE with c z², flat to first order at z = 0
        controller = (f'ode: {{states: {{z: 0}}, dynamics: {{z: "-({_num(a0)})*z - y + '
                      f'({_num(c)})*z**2"}}, output: "({_num(b0 - a0 * b1)})*z - '
                      f'({_num(b1)})*y"}}')
    spec = _sampled_spec(name, dyn, controller, rate, method, [
        "reference: {step: 0}", "checks: {lyapunov: {certificates: [linearization]}}"])
    return Case("sampled", name, spec, {"radius": radius, "method": method, "rate": rate})


def _sampled_plant(draw: st.DrawFn, two: bool, q: float
                   ) -> tuple[np.ndarray, np.ndarray, dict[str, str]]:
    """A, B and the dynamics of x' = A x + B u (+ q x1², flat at the origin), y = x1: a
    double integrator with feedback (two states) or one state."""
    if two:
        A = np.array([[0.0, 1.0], [draw(SMALL), draw(SMALL)]])
        B = np.array([[0.0], [1.0]])
        dyn = {"x1": "x2" + (f" + ({_num(q)})*x1**2" if q else ""),
               "x2": f"({_num(A[1, 0])})*x1 + ({_num(A[1, 1])})*x2 + u"}
    else:
        A = np.array([[draw(SMALL)]])
        B = np.array([[1.0]])
        dyn = {"x1": f"({_num(A[0, 0])})*x1 + u" + (f" + ({_num(q)})*x1**2" if q else "")}
    return A, B, dyn


def _sampled_spec(name: str, dyn: dict[str, str], controller: str, rate: float, method: str,
                  rest: list[str]) -> str:
    """The spec of the plant ``dyn`` (y = x1) under ``controller`` sampled at ``rate`` by
    ``method``, then the lines ``rest`` (reference, disturbances, checks)."""
    return "\n".join([
        "nlverify: 1", f"name: {name}", "plant:",
        "  states: {" + ", ".join(f"{s}: 0" for s in dyn) + "}",
        "  inputs: [u]", "  outputs: {y: x1}", f"  dynamics: {_yaml_map(dyn)}",
        f"controller: {{{controller}, "
        f"sampling: {{rate_hz: {_num(rate)}, method: {method}}}}}", *rest]) + "\n"


@st.composite
def sampled_sweep_cases(draw: st.DrawFn) -> Case:
    """A 1- or 2-state LTI plant under a sampled first-order controller (as
    :func:`sampled_cases`, linear) with a montecarlo sweep of rate_hz over three rates,
    under a sensor bias; the truth is the spectral radius at each rate by python-control
    (a kind ``sampled`` case: its judge reads the sweep points)."""
    A, B, dyn = _sampled_plant(draw, draw(st.booleans()), 0.0)
    num = [draw(st.integers(0, 8).map(lambda k: k / 4)),
           draw(st.integers(1, 12).map(lambda k: k / 4))]
    den = [1.0, draw(st.integers(1, 16).map(lambda k: k / 4))]
    rates = sorted(draw(st.sets(st.sampled_from([1.0, 2.0, 5.0, 10.0, 50.0]), min_size=3,
                                max_size=3)), reverse=True)
    method = draw(st.sampled_from(["zoh", "tustin", "euler", "rk4"]))
    # keyed as the sweep names its points (rate_hz=50)
    radii = {f"{r:g}": oracles.sampled_loop_radius(A, B, num, den, r, method) for r in rates}
    assume(all(abs(v - 1) > 1e-6 for v in radii.values()))  # the circle itself: not judged
    name = _name("sampled")
    spec = _sampled_spec(name, dyn, f"tf: {{num: {num}, den: {den}}}", rates[0], method, [
        "reference: {step: 1}", "disturbances: {u2: {bound: 0.1}}",
        # a short search (horizon 1, extended to 2 at most) misses slow divergences, which
        # the exact poles must then catch
        "checks: {montecarlo: {samples: 2, adversarial: false, horizon: 1, extend: 2, "
        "horizon_budget: 2, sweep: {parameter: rate_hz, values: "
        f"[{', '.join(_num(r) for r in rates)}]}}}}}}"])
    return Case("sampled", name, spec, {"radius": radii[f"{rates[0]:g}"], "method": method,
                                        "rate": rates[0], "radii": radii})


# --- class 5: the design's "(proved)" bounds -------------------------------------------------

BETAS = ("(c + d1)**2", "c + d1**2", "(c + d1)**3", "c + d1", "(c + d1)*(c + 2 + d1)",
         "c + y**2 + d1", "(c + d1)**2 + y**2")


@st.composite
def design_cases(draw: st.DrawFn) -> Case:
    """y' = α(y, d) + β(y, d₁)(u + u1) (one state), or x1' = x2, x2' = α + βu (two), with β
    from templates with a random c and box of d₁ (β vanishes inside the box for some
    draws)."""
    beta_t = draw(st.sampled_from(BETAS))
    c = draw(st.sampled_from([-3.0, -1.5, -0.5, 0.5, 1.0, 1.5, 2.5, 4.0]))
    b = draw(st.sampled_from([0.25, 0.5, 1.0, 2.0]))
    two = draw(st.booleans())
    first = "x1" if two else "y"
    beta = beta_t.replace("c", f"({_num(c)})").replace("y", first)
    alpha = draw(st.sampled_from(["y**2", "y*d1", "-y + d1", "y**3 + d1**2"])).replace("y",
                                                                                       first)
    name = _name("design")
    if two:
        plant = ("  states: {x1: 0, x2: 0}\n  outputs: {x1: x1, x2: x2}\n"
                 f"  dynamics: {{x1: \"x2\", x2: \"{alpha} + ({beta})*u\"}}\n")
        states, A, B = ["x1", "x2"], [[0, 1], [0, 0]], [[0], [1]]
    else:
        plant = ("  states: {y: 0}\n  outputs: {y: y}\n"
                 f"  dynamics: {{y: \"{alpha} + ({beta})*u\"}}\n")
        states, A, B = ["y"], [[0]], [[1]]
    spec = (f"nlverify: 1\nname: {name}\nplant:\n{plant}controller: {{map: \"0\"}}\n"
            f"disturbances: {{d1: {{bound: {_num(b)}}}}}\nreference: {{step: 1.0}}\n")
    return Case("design", name, spec, {"states": states, "beta": beta,
                                       "beta_disturbance": "d1", "box": [-b, b],
                                       "A": A, "B": B})


# --- class: Lur'e loops (circle, popov) --------------------------------------------------------

LURE_FUNCTIONS = {"tanh": ("tanh({})",), "atan": ("atan({})",), "sat": ("sat({})",)}


@st.composite
def lure_cases(draw: st.DrawFn) -> Case:
    """x' = A x + b·g·φ̃(cᵀx) + e·d1, φ one of tanh, atan, sat (sector and slope [0, 1]), 2
    or 3 states, A with a stable-leaning diagonal, a gain g of either sign (sometimes
    beyond what any certificate proves), 0 or 1 disturbance in a random box. φ̃ = φ, or
    φ(σ + d0) − φ(d0) (the channel away from φ's zero: its slope is the sector), or the
    loop is an 𝓛 plant whose outputs x carry it (M = (x1, x2 + g·φ(c1 x1)), the chain of
    two integrators, u = −Kx): the certificates must change coordinates to see it.
    Certificates: circle and popov; truth: the matrices, the sector and the offset."""
    variant = draw(st.sampled_from(["ode", "ode", "shifted", "plant_outputs"]))
    if variant == "plant_outputs":
        return draw(_lure_l_plant())
    n = draw(st.integers(2, 3))
    names = [f"x{i + 1}" for i in range(n)]
    rows = []
    for i in range(n):
        row = draw(st.lists(SMALL, min_size=n, max_size=n))
        row[i] = draw(st.sampled_from([-3.0, -2.0, -1.0, -0.5]))
        rows.append(row)
    b = draw(st.lists(SMALL, min_size=n, max_size=n).filter(any))
    c = draw(st.lists(SMALL, min_size=n, max_size=n).filter(any))
    g = draw(GAINS)
    function = draw(st.sampled_from(sorted(LURE_FUNCTIONS)))
    offset = draw(st.sampled_from([-1.0, -0.5, 0.5, 1.0])) if variant == "shifted" else 0.0
    tool_f = LURE_FUNCTIONS[function][0]
    channel = (f"({tool_f.format(f'{_lin(c, names)} + ({_num(offset)})')} - "
               f"{tool_f.format(_num(offset))})" if offset else tool_f.format(_lin(c, names)))
    disturbed = draw(st.integers(0, 4)) > 0
    e = draw(st.lists(st.sampled_from([0.0, 1.0, -1.0, 0.5]), min_size=n, max_size=n)
             .filter(any)) if disturbed else [0.0] * n
    bound = draw(BOUNDS)
    tool = []
    for i in range(n):
        terms = [_lin(rows[i], names)]
        if b[i]:
            terms.append(f"({_num(b[i] * g)})*{channel}")
        if e[i]:
            terms.append(f"({_num(e[i])})*d1")
        tool.append(" + ".join(terms))
    tool[0] += " + u"
    name = _name("lure")
    spec = _ode_spec(name, names, dict(zip(names, tool, strict=True)),
                     disturbances={"d1": bound} if disturbed else None,
                     checks="{lyapunov: {certificates: [circle, popov]}}")
    return Case("lure", name, spec, {
        "states": names, "disturbances": ["d1"] if disturbed else [],
        "bounds": [bound] if disturbed else [], "rhs": tool, "function": function,
        "offset": offset, "A": rows, "B": [[v * g] for v in b], "C": [c],
        "E": [[v] for v in e] if disturbed else [[] for _ in e], "sector": [0.0, 1.0]})


GAINS = st.sampled_from([-4.0, -2.0, -1.0, -0.5, 0.5, 1.0, 2.0, 4.0])


@st.composite
def _lure_l_plant(draw: st.DrawFn) -> Case:
    """x1' = x2 + g·φ(c1 x1), x2' = −k1 x1 − k2 x2 + u1 in the plant's outputs; the plant's
    states are ξ = M(x) = (x1, x2 + g·φ(c1 x1)) with F = ∂M2/∂x1 · x1'."""
    function = draw(st.sampled_from(["atan", "tanh"]))  # smooth: M must be
    g, c1 = draw(GAINS), draw(st.sampled_from([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0]))
    k1, k2 = draw(st.sampled_from([0.5, 1.0, 2.0, 4.0, 8.0])), draw(st.sampled_from(
        [0.5, 1.0, 2.0, 3.0, 6.0]))
    bound = draw(BOUNDS)
    name = _name("lure")
    f = f"({_num(g)})*{function}(({_num(c1)})*s)"
    spec = (f"nlverify: 1\nname: {name}\nplant:\n  class: L\n  output: [x1, x2]\n"
            "  M:\n    map: [\"x1\", \"x2 + f(x1)\"]\n"
            "  P:\n    ss: {A: [[0, 1], [0, 0]], B: [[0], [1]], C: [[1, 0], [0, 1]]}\n"
            "  F: \"diff(f(x1), x1)*(x2 + f(x1))\"\n"
            f"  functions: {{f: \"{f}\"}}\n"
            f"controller:\n  gain: [[{_num(k1)}, {_num(k2)}]]\n"
            f"disturbances: {{u1: {{bound: {_num(bound)}}}}}\n"
            "checks: {lyapunov: {certificates: [circle, popov]}}\n")
    return Case("lure", name, spec, {
        "states": ["x1", "x2"], "disturbances": ["u1"], "bounds": [bound],
        "rhs": [f"x2 + {f.replace('s)', 'x1)')}", f"-{k1}*x1 - {k2}*x2 + u1"],
        "function": function, "offset": 0.0, "A": [[0.0, 1.0], [-k1, -k2]],
        "B": [[g], [0.0]], "C": [[c1, 0.0]], "E": [[0.0], [1.0]], "sector": [0.0, 1.0]})


# --- class: step-response requirements of LTI loops ----------------------------------------------

REQUIREMENT_LIMITS = {"overshoot": st.sampled_from([0.02, 0.05, 0.1, 0.2, 0.4]),
                      "settling_time": st.sampled_from([1.0, 2.0, 5.0, 10.0, 20.0]),
                      "rise_time": st.sampled_from([0.25, 0.5, 1.0, 2.0, 4.0]),
                      "steady_state_error": st.sampled_from([0.01, 0.05, 0.2, 0.5])}


@st.composite
def requirements_cases(draw: st.DrawFn) -> Case:
    """The 𝓛 plant P = 1/((s + a)(s + b)), with an integrator or without, under u = k(r − y):
    a stable closed loop k/(den + k) (k below the Routh bound ab(a + b) with the
    integrator). Truth: its step figures by scipy (oracles.step_figures); a draw whose
    figure lies within 1 % of its limit is not judged (the verdict there is the grid's)."""
    a, b = draw(st.integers(2, 16).map(lambda k: k / 4)), draw(st.integers(2, 16).map(
        lambda k: k / 4))
    integrator = draw(st.booleans())
    den = np.polymul([1.0, a + b, a * b], [1.0, 0.0] if integrator else [1.0])
    routh = a * b * (a + b) if integrator else 64.0
    k = draw(st.integers(1, 15).map(lambda j: j / 16)) * routh
    k = math.floor(k * 4) / 4 or 0.25
    closed = np.polyadd(den, [k])
    assume(float(np.max(np.roots(closed).real)) < -0.25)  # settled long before t = 100
    truth = oracles.step_figures([k], closed)
    limits = {name: draw(limit) for name, limit in REQUIREMENT_LIMITS.items()
              if draw(st.booleans())} or {"overshoot": 0.1}
    assume(all(abs(truth[n] - v) > 0.01 * v for n, v in limits.items()))
    name = _name("requirements")
    spec = (f"nlverify: 1\nname: {name}\nplant:\n  class: L\n  M: identity\n"
            f"  P: {{tf: {{num: [1], den: {[float(c) for c in den]}}}}}\n  F: [\"0\"]\n"
            f"controller: {{gain: {_num(k)}}}\nreference: {{step: 1.0}}\n"
            "checks: {requirements: {" + ", ".join(f"{n}: {_num(v)}" for n, v in limits.items())
            + "}}\n")
    return Case("requirements", name, spec, {"figures": truth, "limits": limits})


# --- class: contraction on a box, through cancellations and non-polynomial terms --------------

CONTRACTION_TERMS = ("tanh(x2)", "sin(x1)*x2", "x1**3", "x1*x2", "x2/(2 + x1**2)", "cos(x2)",
                     "x1*tanh(x1)")
# the same function written two ways: their difference is 0, which the tool must find
# symbolically or enclose (either way, not claim a rate the loop lacks)
CANCELLING = (("(x{i} + 1)**2", "x{i}**2 + 2*x{i} + 1"),
              ("sin(2*x{i})", "2*sin(x{i})*cos(x{i})"),
              ("cos(x{i})**2", "1 - sin(x{i})**2"),
              ("tanh(x{i})*(1 + x{j}**2)", "tanh(x{i}) + tanh(x{i})*x{j}**2"))


@st.composite
def contraction_cases(draw: st.DrawFn) -> Case:
    """x' = A x + k·φ(x) + c·(ψ(x) − ψ(x) written another way) (+ e·d1), 2 states, on a
    random box of states: the Jacobian is constant after cancellation, or varies through
    tanh, sin, cubes, products and a division. Certificate: contraction; truth: the rhs,
    against which a claimed metric is sampled (JᵀP + PJ + 2ρP at the box's corners,
    centre and random points)."""
    names = ["x1", "x2"]
    base = [[draw(st.sampled_from([-3.0, -2.0, -1.0, -0.5])), draw(QUARTERS)],
            [draw(QUARTERS), draw(st.sampled_from([-3.0, -2.0, -1.0, -0.5]))]]
    rhs = [_lin(row, names) for row in base]
    for i in range(2):
        if draw(st.booleans()):
            k = draw(st.sampled_from([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0]))
            rhs[i] += f" + ({_num(k)})*{draw(st.sampled_from(CONTRACTION_TERMS))}"
        if draw(st.booleans()):
            one, other = draw(st.sampled_from(CANCELLING))
            at = {"i": draw(st.integers(1, 2)), "j": draw(st.integers(1, 2))}
            c = draw(st.sampled_from([-2.0, -1.0, 1.0, 2.0]))
            rhs[i] += f" + ({_num(c)})*{one.format(**at)} - ({_num(c)})*({other.format(**at)})"
    disturbed = draw(st.booleans())
    bound = draw(BOUNDS)
    if disturbed:
        rhs[0] += " + d1"
    r = draw(st.sampled_from([0.25, 0.5, 1.0, 2.0]))
    name = _name("contraction")
    spec = _ode_spec(name, names, {"x1": rhs[0] + " + u", "x2": rhs[1]},
                     disturbances={"d1": bound} if disturbed else None,
                     checks="{lyapunov: {certificates: [contraction], region: "
                            f"{{x1: [{-r}, {r}], x2: [{-r}, {r}]}}}}}}")
    return Case("contraction", name, spec, {
        "states": names, "disturbances": ["d1"] if disturbed else [],
        "bounds": [bound] if disturbed else [], "rhs": rhs})


# --- class: harmonic reductions of PI loops ------------------------------------------------

@st.composite
def harmonics_cases(draw: st.DrawFn) -> Case:
    """P = 1/(s + a) under the PI controller k + ki/s on r − y and a baseline PI, a
    periodic disturbance at the output (y = x + d) or the input (u1), its fundamental f0
    and three harmonics. Truth: the reduction at harmonic k is |S_base| / |S| at
    2π k f0 in dB (python-control, oracles.sensitivity_reduction), P cancelling for the
    input disturbance; limits near it, none within 0.02 dB of it (the measurement's own
    resolution there)."""
    a = draw(st.sampled_from([0.5, 1.0, 2.0]))
    gains = st.tuples(st.sampled_from([1.0, 2.0, 4.0, 8.0, 16.0]),
                      st.sampled_from([1.0, 2.0, 4.0, 8.0]))
    (k, ki), (kb, kib) = draw(gains), draw(gains)
    f0 = draw(st.sampled_from([0.5, 1.0, 2.0]))
    output = draw(st.booleans())
    slowest = min(oracles.pi_decay(a, k, ki), oracles.pi_decay(a, kb, kib))
    assume(slowest > 1.0)  # settled (e^-12) within 12 s
    truth = oracles.sensitivity_reduction(a, (k, ki), (kb, kib), f0, 3)
    offsets = [draw(st.sampled_from([-1.0, -0.2, 0.2, 1.0])) for _ in range(3)]
    limits = [t + o for t, o in zip(truth, offsets, strict=True)]
    name = _name("harmonics")
    channel = "d" if output else "u1"
    spec = (f"nlverify: 1\nname: {name}\nplant:\n  states: {{x: 0}}\n  inputs: [u]\n"
            f"  outputs: {{y: \"x{' + d' if output else ''}\"}}\n"
            f"  dynamics: {{x: \"-{_num(a)}*x + u\"}}\n"
            "controller:\n  ode: {states: {xc: 0}, dynamics: {xc: \"r - y\"}, "
            f"output: \"{_num(k)}*(r - y) + {_num(ki)}*xc\"}}\n"
            f"disturbances:\n  {channel}: {{periodic: {{f0: {_num(f0)}, "
            "amplitudes: [0.3, 0.1, 0.05], phases: [0, 1, 2]}}\n"
            "reference: {step: 0}\n"
            f"checks:\n  harmonics: {{fundamental_hz: {_num(f0)}, count: 3, baseline: "
            "{controller: {ode: {states: {xc: 0}, dynamics: {xc: \"r - y\"}, "
            f"output: \"{_num(kb)}*(r - y) + {_num(kib)}*xc\"}}}}}}, "
            f"min_reduction_db: {[round(v, 6) for v in limits]}, "
            f"settle: {_num(math.ceil(12 / slowest))}, periods: 2, dt: 0.01, "
            "engine: numpy}\n")
    return Case("harmonics", name, spec, {"reduction_db": truth, "limits": limits})
