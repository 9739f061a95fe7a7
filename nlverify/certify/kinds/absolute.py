"""The absolute-stability results (circle and Popov) of a Lur'e loop: the check result,
its evidence, and the sets in words.

``proved`` only when the LMI passed the exact re-verification (nlverify.certify.absolute);
never ``falsified`` (an infeasible LMI proves nothing of the loop); otherwise
``inconclusive`` with the reason.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import sympy as sp

from nlverify.certify import exact
from nlverify.certify.absolute import AbsoluteCertificate, certify
from nlverify.certify.kinds.common import (
    box_text,
    certificate,
    point_text,
    quadratic_text,
    result,
)
from nlverify.certify.kinds.levels import bounding_box
from nlverify.certify.loop import CertLoop
from nlverify.certify.lure import LureForm, lure_form
from nlverify.expr.enclosure import NoInterval, bound
from nlverify.verdicts import CheckResult, Verdict


def absolute(cert_loop: CertLoop, popov: bool) -> CheckResult:
    """The circle (``popov`` False) or Popov certificate of the loop's Lur'e form."""
    name = "popov" if popov else "circle"
    form = lure_form(cert_loop)
    if isinstance(form, str):
        return result(name, Verdict.INCONCLUSIVE, f"not applicable: {form}", {},
                      certificate(method=name, states=cert_loop.names, status="not_lure"))
    cert = certify(form, popov)
    # the form's own coordinates (the plant's outputs, for an 𝓛 plant) as a loop's names
    view = dataclasses.replace(cert_loop, states=tuple(sp.Symbol(n) for n in form.names),
                               center=form.center)
    sectors = "; ".join(f"{ch.text}{' less its value at x*' if ch.shifted else ''} in "
                        f"sector [{float(ch.sector[0]):g}, {float(ch.sector[1]):g}]"
                        for ch in form.channels)
    where = "" if form.coordinates == "the loop's states" else f", in {form.coordinates}"
    metrics: dict[str, float] = {"solve_time_s": cert.solve_time_s, "programs": cert.programs}
    if not cert.proved or cert.P is None or cert.level is None:
        return result(name, Verdict.INCONCLUSIVE,
                      f"no {name} certificate for {sectors}{where}: {cert.reason}. This is "
                      "no proof of instability", metrics,
                      certificate(method=name, states=list(form.names), status="infeasible",
                                  center=[float(c) for c in form.center],
                                  solve_time_s=cert.solve_time_s,
                                  rechecked={"channels": _channels(form)}))
    V = quadratic_text(cert.P, view) + _integral_text(form, cert)
    region: dict[str, list[float]] = {}
    bounds: dict[str, float] = {}
    if cert.level > 0:
        region = bounding_box(view, cert.P, cert.level)
        region.update(_plant_box(form, region))
        metrics["level"] = exact.up(cert.level)
    if cert.gain is not None:
        bounds["l2_gain"] = cert.gain
        metrics["l2_gain"] = cert.gain
    evidence = certificate(
        method=name, states=list(form.names), V=V, P=exact.to_float(cert.P).tolist(),
        center=[float(c) for c in form.center],
        level=exact.up(cert.level) if cert.level > 0 else None, region=region,
        margins={"epsilon": float(cert.epsilon)}, bounds=bounds, status="optimal",
        solve_time_s=cert.solve_time_s,
        rechecked={"identity": "-L >= 0 and P > 0 by exact LDL^T in rationals (P and the "
                               "multipliers rounded to 2^-40)",
                   "coordinates": form.coordinates, "channels": _channels(form),
                   "multipliers": {"lambda": [float(v) for v in cert.lam],
                                   "q": [float(v) for v in cert.q],
                                   "mu": [float(v) for v in cert.mu]}})
    stable = (f"x* = {point_text(view)} is globally asymptotically stable for w = 0"
              + (f" (V' <= -{float(cert.epsilon):.4g} V)" if form.w_names else
                 " (V' <= -|x - x*|^2/2)"))
    if cert.level == 0:  # no disturbance, or none that reaches the loop
        summary = f"V = {V}{where}, {sectors}: {stable} (LMI re-verified exactly)"
    else:
        boxes = ", ".join(f"{k} in [{lo:.6g}, {hi:.6g}]" for k, (lo, hi) in region.items())
        gain = ("" if cert.gain is None else
                f"; L2 gain from w to x - x* <= {cert.gain:.6g}")
        summary = (f"V = {V}{where}, {sectors}: {stable}; for every {box_text(cert_loop)} "
                   f"every trajectory enters V <= {float(cert.level):.6g} and stays: "
                   f"{boxes}{gain} (LMIs re-verified exactly)")
    return result(name, Verdict.PROVED, summary, metrics, evidence)


def _channels(form: LureForm) -> list[dict[str, object]]:
    return [{"phi": ch.text, "sector": [float(ch.sector[0]), float(ch.sector[1])],
             "shifted": ch.shifted, "c": [float(v) for v in ch.c],
             "d": [float(v) for v in ch.d]} for ch in form.channels]


def _integral_text(form: LureForm, cert: AbsoluteCertificate) -> str:
    """The Lur'e–Postnikov terms 2 q ∫₀^σ (φ̃(s) − α s) ds, those with q > 0."""
    out = ""
    for ch, q in zip(form.channels, cert.q, strict=True):
        if q > 0:
            sigma = sp.Add(*(sp.Rational(c.numerator, c.denominator) * sp.Symbol(n)
                             for c, n in zip(ch.c, form.names, strict=True)))
            phi = (f"{ch.function}(s + {float(ch.offset):g}) - {ch.function}"
                   f"({float(ch.offset):g})" if ch.shifted else f"{ch.function}(s)")
            integrand = phi if ch.sector[0] == 0 else f"{phi} - ({float(ch.sector[0]):g})*s"
            out += f" + 2*{float(q):.6g}*int_0^({sigma}) ({integrand}) ds"
    return out


def _plant_box(form: LureForm, region: dict[str, list[float]]) -> dict[str, list[float]]:
    """For a form in the plant's outputs, the box of the plant's states xp = M(x) over the
    box of x (arb enclosures, rounded outward)."""
    box = {k: (Fraction(lo), Fraction(hi)) for k, (lo, hi) in region.items()}
    out = {}
    for name, expr in form.plant_states:
        try:
            lo, hi = bound(expr, {s: box[s.name] for s in expr.free_symbols})
        except NoInterval:
            continue
        out[name] = [lo, hi]
    return out
