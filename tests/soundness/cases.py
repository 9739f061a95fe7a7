"""Cases of the soundness harness: a spec with its independently computed truth, the run of
the tool on it (library API, or the CLI), and the judge that lists the false claims.

A :class:`Case` is plain data (YAML in the regression corpus): ``kind`` selects the judge,
``spec`` is the YAML text given to the tool, ``truth`` what the oracles computed when the
case was drawn (exact eigenvalues, a map's sup |F'|, an LTI loop's poles) and the loop's
own expressions, from which the claim-dependent oracles (simulations from the claimed set)
are recomputed at judge time.
"""

from __future__ import annotations

import dataclasses
import math
import re
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
import yaml

from tests.soundness import oracles

KINDS = ("kink", "polytope", "states_box", "map", "montecarlo", "design", "polynomial",
         "robust", "taylor", "sampled", "lure", "contraction", "requirements", "harmonics")


@dataclasses.dataclass(frozen=True)
class Case:
    """One drawn (or kept) loop: what to run and the truth to judge it by."""

    kind: str
    name: str
    spec: str
    truth: dict[str, Any]
    note: str = ""  # what was found (corpus entries)

    def to_yaml(self) -> str:
        return yaml.safe_dump(dataclasses.asdict(self), sort_keys=False, width=100,
                              allow_unicode=True)

    @classmethod
    def from_yaml(cls, text: str) -> Case:
        data = yaml.safe_load(text)
        return cls(**data)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """The tool's answer: per target its verdict, metrics and evidence (JSON); ``error``
    when it raised something other than a refusal of the spec (exit 2)."""

    results: dict[str, dict[str, Any]]
    error: str | None = None
    refused: str | None = None


# --- running the tool ------------------------------------------------------------------------

def _failed(exc: BaseException) -> Outcome:
    """The outcome of a run that raised: a refusal (exit 2) is no finding; any other error
    of nlverify, an internal error (exit 4 in the CLI) or a solver's panic (a
    BaseException) is one."""
    from nlverify.errors import NlverifyError

    if isinstance(exc, NlverifyError):
        if exc.exit_code == 2:
            return Outcome({}, refused=str(exc))
        return Outcome({}, error=f"{type(exc).__name__} (exit {exc.exit_code}): {exc}")
    return Outcome({}, error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")


def run_check(case: Case, folder: Path) -> Outcome:
    """``nlverify check`` through the library (nothing stored)."""
    from nlverify.app.check import check_spec

    path = folder / f"{case.name}.yaml"
    path.write_text(case.spec)
    try:
        run = check_spec(str(path), db_path=str(folder / "unused.db"), command="check",
                         store_results=False)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:
        return _failed(exc)
    return Outcome({f"{r.check}:{r.target}": r.to_json(evidence=True) for r in run.results})


def run_design(case: Case, folder: Path) -> Outcome:
    """``nlverify design damping`` through the library: its "checks" sentences as one
    result, target ``design:checks``."""
    from nlverify.app.design import design_damping_file
    from nlverify.design.gain import GainChoice

    src, out = folder / f"{case.name}.yaml", folder / f"{case.name}-damped.yaml"
    src.write_text(case.spec)
    try:
        written = design_damping_file(str(src), str(out), GainChoice())
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:
        return _failed(exc)
    return Outcome({"design:checks": {"verdict": "", "metrics": {},
                                       "evidence": written.to_json()}})


def run_case(case: Case, folder: Path) -> Outcome:
    return run_design(case, folder) if case.kind == "design" else run_check(case, folder)


def outcome_from_cli(run_cli: Callable[..., tuple[int, str, str]], case: Case,
                     folder: Path) -> Outcome:
    """The same run through the CLI (``nlverify check --json --no-store`` or ``nlverify
    design damping --json``). ``check --json`` carries no evidence, so the judges that
    need the claimed P or level see only the verdicts and metrics."""
    import json

    path = folder / f"{case.name}.yaml"
    path.write_text(case.spec)
    if case.kind == "design":
        code, out, err = run_cli("design", "damping", str(path), "-o",
                                 str(folder / f"{case.name}-cli.yaml"), "--force", "--json")
        if code == 2:
            return Outcome({}, refused=err or out)
        if code != 0:
            return Outcome({}, error=f"exit {code}: {err or out}")
        return Outcome({"design:checks": {"verdict": "", "metrics": {},
                                           "evidence": json.loads(out)}})
    code, out, err = run_cli("check", str(path), "--json", "--no-store")
    if code == 2:
        return Outcome({}, refused=err or out)
    if code not in (0, 1, 3):
        return Outcome({}, error=f"exit {code}: {err or out}")
    data = json.loads(out)
    return Outcome({f"{c['check']}:{c['target']}": c for c in data["checks"]})


# --- judging -----------------------------------------------------------------------------------

def _symbols(names: list[str]) -> list[sp.Symbol]:
    return [sp.Symbol(n, real=True) for n in names]


def _rhs(truth: dict[str, Any]) -> tuple[list[sp.Expr], list[sp.Symbol], list[sp.Symbol]]:
    states = _symbols(truth["states"])
    dist = _symbols(truth.get("disturbances", []))
    local = {s.name: s for s in [*states, *dist]}
    rhs = [sp.sympify(e, locals=local) for e in truth["rhs"]]
    return rhs, states, dist


def _numeric(truth: dict[str, Any]) -> Callable[[np.ndarray], np.ndarray]:
    rhs, states, _ = _rhs(truth)
    modules = [{"Max": np.maximum, "Min": np.minimum}, "numpy"]
    f = sp.lambdify([states], rhs, modules)
    return lambda x: np.asarray(f(x), dtype=float).reshape(len(states))


def judge(case: Case, outcome: Outcome) -> list[str]:
    """Every false claim of the tool on this case (empty: none found), each as
    "target: why it is false". An internal error is reported too."""
    if outcome.error is not None:
        return [f"internal error: {outcome.error.splitlines()[0]}"]
    found: list[str] = []
    for target, data in outcome.results.items():
        why = JUDGES[case.kind](case.truth, target, data)
        if why:
            found.append(f"{target} {data.get('verdict', '')}: {why}")
    return found


def _judge_kink(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    if target != "lyapunov:linearization":
        return None
    verdict, stable = data["verdict"], truth["stable"]
    growth = float(truth["exponent"])  # 'inf' (an escape) is kept as text in YAML
    if verdict == "proved" and stable is False:
        return (f"proved stable, but a solution grows (exponent {growth:.3g}); "
                f"piece abscissae {truth['piece_abscissae']}")
    if verdict == "falsified" and stable is True:
        return (f"falsified, but every solution decays (exponent {growth:.3g}); "
                f"piece abscissae {truth['piece_abscissae']}")
    ev = data.get("evidence", {})
    if verdict == "proved" and ev.get("P") is not None and ev.get("rate"):
        return oracles.quadratic_decay_refutes(_numeric(truth), np.array(ev["P"]),
                                               np.zeros(len(truth["states"])),
                                               float(ev["rate"]))
    return None


def _judge_polynomial(truth: dict[str, Any], target: str, data: dict[str, Any]
                      ) -> str | None:
    verdict, ev = data["verdict"], data.get("evidence", {})
    if target == "lyapunov:linearization":
        if truth["abscissa"] is None:  # a kink at x*: the kink class judges these
            return None
        rate = data.get("metrics", {}).get("rate")
        return oracles.linearization_refutes(verdict, truth["abscissa"],
                                             rate if verdict == "proved" else None)
    if target == "lyapunov:contraction" and verdict == "proved" and ev.get("P") is not None:
        rhs, states, dist = _rhs(truth)
        region = ev.get("region") or {}
        if not all(s.name in region for s in states):
            return "proved contraction, but the evidence names no region for every state"
        box = [tuple(region[s.name]) for s in states] + [(-b, b) for b in truth["bounds"]]
        jac = sp.Matrix(rhs).jacobian(sp.Matrix(states))
        return oracles.contraction_refutes(jac, [*states, *dist], box, np.array(ev["P"]),
                                           float(ev["rate"]))
    if verdict != "proved" or target not in ("lyapunov:ultimate_bound",
                                             "lyapunov:region_of_attraction"):
        return None
    if ev.get("P") is None or ev.get("level") is None:
        return None
    rhs, states, dist = _rhs(truth)
    loop = oracles.Loop.from_sympy(rhs, states, dist, truth.get("bounds", []))
    P, center, level = np.array(ev["P"]), np.array(ev["center"]), float(ev["level"])
    if target == "lyapunov:region_of_attraction":
        return oracles.region_of_attraction_refutes(loop, P, center, level)
    names = truth["states"]
    box = {names.index(k): (v[0], v[1]) for k, v in (ev.get("region") or {}).items()
           if k in names}
    return oracles.level_set_refutes(loop, P, center, level, box=box)


def _judge_robust(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    """A proved robust region: simulated from both its levels (robust_region_refutes), and
    its boxes must hold {V <= c}: |x_i - x*_i| <= sqrt(c (P^-1)_ii)."""
    ev = data.get("evidence", {})
    if (target != "lyapunov:robust_region" or data["verdict"] != "proved"
            or ev.get("P") is None or ev.get("level") is None):
        return None
    rhs, states, dist = _rhs(truth)
    loop = oracles.Loop.from_sympy(rhs, states, dist, truth["bounds"])
    P, center = np.array(ev["P"]), np.array(ev["center"])
    outer, inner = float(ev["level"]), float(ev["bounds"]["level_in"])
    if not 0 < inner <= outer:
        return f"the levels are not 0 < c_in <= c_out: {inner}, {outer}"
    inverse = np.linalg.inv(P)
    for i, name in enumerate(truth["states"]):
        for which, c in (("out", outer), ("in", inner)):
            half = math.sqrt(c * inverse[i, i])
            lo, hi = ev["bounds"][f"{name}_{which}_min"], ev["bounds"][f"{name}_{which}_max"]
            inside = half * (1 - oracles.REL)
            if lo > center[i] - inside or hi < center[i] + inside:
                return (f"the box [{lo:.6g}, {hi:.6g}] of {name} does not hold V <= {c:.6g} "
                        f"(half-width {half:.6g})")
    return oracles.robust_region_refutes(loop, P, center, outer, inner,
                                         float(ev["margins"]["epsilon"]))


def _judge_taylor(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    """A proved region of attraction of a non-polynomial loop: inside the box of its
    Taylor model, V' of the true loop negative on it (sampled), and simulated from its
    boundary (region_of_attraction_refutes)."""
    ev = data.get("evidence", {})
    if (target != "lyapunov:region_of_attraction" or data["verdict"] != "proved"
            or ev.get("P") is None or ev.get("level") is None):
        return None
    rhs, states, dist = _rhs(truth)
    P, center, level = np.array(ev["P"]), np.array(ev["center"]), float(ev["level"])
    region = (ev.get("rechecked") or {}).get("taylor_region") or {}
    if not region and not all(e.is_polynomial(*states) for e in rhs):
        return "proved for a non-polynomial loop, but the evidence names no Taylor region"
    inverse = np.linalg.inv(P)
    for i, name in enumerate(truth["states"] if region else []):
        half = math.sqrt(level * inverse[i, i])
        lo, hi = region.get(name, (math.inf, -math.inf))
        if lo > center[i] - half * (1 - oracles.REL) or hi < center[i] + half * (1 - oracles.REL):
            return f"V <= c leaves the Taylor region [{lo}, {hi}] of {name}"
    loop = oracles.Loop.from_sympy(rhs, states, dist, [])
    return (oracles.vdot_refutes(loop, P, center, level)
            or oracles.region_of_attraction_refutes(loop, P, center, level))


def _judge_polytope(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    if target != "lyapunov:polytope" or data["verdict"] != "proved":
        return None
    rhs, states, _ = _rhs(truth)
    box_symbols = {sp.Symbol(k, real=True): tuple(v) for k, v in truth["box"].items()}
    params = {sp.Symbol(k): sp.Symbol(k, real=True) for k in truth["box"]}
    jac = sp.Matrix(rhs).xreplace(params).jacobian(sp.Matrix(states))
    rest = {s: 0 for s in jac.free_symbols if s not in box_symbols}
    ev = data.get("evidence", {})
    P = None if ev.get("P") is None else np.array(ev["P"])
    return oracles.polytope_refutes(jac.xreplace(rest), box_symbols, P, ev.get("rate"),
                                    per_axis=truth.get("per_axis", 7))


def _judge_map(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    if target != "incremental:F":
        return None
    t = oracles.MapTruth(truth["stable"], float(truth["lipschitz"]), float(truth["spread"]),
                         truth["growth_order"])
    return oracles.map_refutes(data["verdict"], t, data.get("metrics", {}))


def _judge_montecarlo(truth: dict[str, Any], target: str, data: dict[str, Any]
                      ) -> str | None:
    poles = np.array([complex(re_, im) for re_, im in truth["poles"]])
    if target == "montecarlo:loop":
        return oracles.montecarlo_refutes(data["verdict"], poles)
    if target == "structure:loop poles":
        return oracles.poles_refutes(data["verdict"], poles)
    return None


_LOWER = re.compile(r"\|β\| ≥ (.+) > 0 \(proved\)")


def _judge_design(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    states = _symbols(truth["states"])
    d = sp.Symbol(truth["beta_disturbance"], real=True)
    local = {s.name: s for s in [*states, d]}
    beta = sp.sympify(truth["beta"], locals=local)
    out = []
    for sentence in data["evidence"].get("checks", []):
        if "(proved)" not in sentence:
            continue
        m = _LOWER.search(sentence)
        if m is None:
            out.append(f"a '(proved)' claim the harness cannot read: {sentence}")
            continue
        lower = sp.sympify(m.group(1).replace("^", "**"), locals=local)
        points = [[float(v)] + [0.0] * (len(states) - 1) for v in np.linspace(-3, 3, 25)]
        why = oracles.lower_bound_refutes(beta, lower, states, d, tuple(truth["box"]),
                                          points)
        if why:
            out.append(f"'{sentence}' is false: {why}")
    ev = data["evidence"]
    if "A" in truth and ev.get("K") is not None and ev.get("P") is not None:
        why = oracles.lyapunov_design_refutes(truth["A"], truth["B"], [ev["K"]], ev["P"])
        if why:
            out.append(why)
    return "; ".join(out) or None


def _judge_sampled(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    point = target.removeprefix("montecarlo:rate_hz=")
    if point != target and "radii" in truth:  # a sweep point (draws.sampled_sweep_cases)
        return oracles.sweep_point_refutes(data["verdict"], float(truth["radii"][point]),
                                           data.get("metrics", {}).get("spectral_radius"))
    if target != "lyapunov:linearization":
        return None
    rho = data.get("metrics", {}).get("rho")
    return oracles.sampled_refutes(data["verdict"], float(truth["radius"]),
                                   rho if data["verdict"] == "proved" else None)


_LURE = {  # the channel functions and their integrals ∫₀^σ φ, for the Popov function
    "tanh": (np.tanh, lambda s: np.log(np.cosh(s))),
    "atan": (np.arctan, lambda s: s * np.arctan(s) - np.log1p(s ** 2) / 2),
    "sat": (lambda s: np.clip(s, -1.0, 1.0),
            lambda s: np.where(np.abs(s) <= 1, s ** 2 / 2, np.abs(s) - 0.5)),
}


def _judge_lure(truth: dict[str, Any], target: str, data: dict[str, Any]) -> str | None:
    if target not in ("lyapunov:circle", "lyapunov:popov") or data["verdict"] != "proved":
        return None
    ev = data.get("evidence")
    if not ev:  # the CLI's check --json: the verdict alone; A + kBC Hurwitz is still owed
        ev = {"P": None, "level": 0.0}
        channel_claim = {"q": 0.0, "c": truth["C"][0]}
    else:
        (channel,) = ev["rechecked"]["channels"]
        # the tool's σ is ± the truth's (sympy takes the sign out of an odd function);
        # both write the same V, as the truth's φ̃ is odd about its own offset
        c = np.array(truth["C"][0])
        if not (np.allclose(channel["c"], c) or np.allclose(channel["c"], -c)):
            return f"the channel's sigma = {channel['c']}·x, but the loop's is ±{c.tolist()}·x"
        channel_claim = {"q": ev["rechecked"]["multipliers"]["q"][0], "c": truth["C"][0]}
        if ev.get("center") != [0.0] * len(truth["states"]):
            return f"x* = {ev.get('center')}, but the loop's equilibrium is 0"
    f, antiderivative = _LURE[truth["function"]]
    d0 = float(truth.get("offset", 0.0))  # φ̃(σ) = φ(σ + d0) − φ(d0), ∫₀^σ φ̃ in closed form
    phi = lambda s: f(s + d0) - f(np.array(d0))  # noqa: E731
    integral = lambda s: (antiderivative(s + d0) - antiderivative(np.array(d0))  # noqa: E731
                          - f(np.array(d0)) * s)
    names = truth["states"]
    region = ev.get("region") or {}
    if ev.get("level") and not all(x in region for x in names):
        return "proved an ultimate bound, but the evidence names no box for every state"
    claim = {"P": ev["P"], "level": ev.get("level") or 0.0, **channel_claim,
             "gain": data.get("metrics", {}).get("l2_gain"), "integral": integral,
             "box": [tuple(region[x]) for x in names] if ev.get("level") else []}
    E = np.array(truth["E"], dtype=float).reshape(len(names), len(truth["bounds"]))
    return oracles.lure_refutes(np.array(truth["A"], dtype=float),
                                np.array(truth["B"], dtype=float),
                                np.array(truth["C"], dtype=float), E,
                                (truth["sector"][0], truth["sector"][1]),
                                np.array(truth["bounds"], dtype=float), phi, claim,
                                circle=target == "lyapunov:circle")


def _judge_requirements(truth: dict[str, Any], target: str, data: dict[str, Any]
                        ) -> str | None:
    figure = target.removeprefix("requirements:")
    if figure == target or figure not in truth["limits"]:
        return None
    return oracles.requirement_refutes(data["verdict"], float(truth["figures"][figure]),
                                       float(truth["limits"][figure]))


def _judge_harmonics(truth: dict[str, Any], target: str, data: dict[str, Any]
                     ) -> str | None:
    if target != "harmonics:reduction":
        return None
    return oracles.harmonics_refute(data["verdict"], list(truth["reduction_db"]),
                                    list(truth["limits"]))


JUDGES: dict[str, Callable[[dict[str, Any], str, dict[str, Any]], str | None]] = {
    "kink": _judge_kink, "polynomial": _judge_polynomial, "polytope": _judge_polytope,
    "states_box": _judge_polytope, "map": _judge_map, "montecarlo": _judge_montecarlo,
    "design": _judge_design, "robust": _judge_robust, "taylor": _judge_taylor,
    "sampled": _judge_sampled, "lure": _judge_lure,
    "contraction": _judge_polynomial,  # its contraction claims, judged the same way
    "requirements": _judge_requirements,
    "harmonics": _judge_harmonics,
}


def finite(x: float) -> float | str:
    """A float for YAML (inf as the string 'inf')."""
    return x if math.isfinite(x) else "inf"
