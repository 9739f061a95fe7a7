"""The report's "Linear analysis" section, through the CLI (`nlverify check`, then
`nlverify report RUN -o page.html`), against python-control computed here independently.

The loop is L = 2/(s(s+1)(s+2)) (P = 1/(s(s+1)(s+2)), u = 2(r − y)): its phase crossover
is ω = √2 with |L| = 2/6 there, so the gain margin is 3 exactly. The page shows 4
significant digits: a value read back is compared at rel 5e-4.
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import control
import pytest
import scipy.signal

from tests.conftest import Cli
from tests.test_linear_cli import DEN, K, loop_spec

SHOWN = 5e-4  # 4 significant digits


def report_of(run_cli: Cli, spec: Path, tmp_path: Path) -> str:
    """The HTML report of a `check --only structure` run of the spec."""
    db = str(tmp_path / "runs.db")
    code, out, err = run_cli("check", str(spec), "--only", "structure", "--db", db, "--json")
    assert code == 0, err
    page = tmp_path / f"{spec.stem}.html"
    code, _, err = run_cli("report", json.loads(out)["run_id"], "--db", db, "-o", str(page))
    assert code == 0, err
    return page.read_text(encoding="utf-8")


def section(page: str, title: str) -> str:
    """The HTML from the section's heading to the next heading."""
    start = page.index(f">{title}</h2>")
    end = page.find("<h2", start)
    return page[start:end if end >= 0 else len(page)]


def figures(part: str) -> dict[str, str]:
    """The section's margin table: figure → value, as shown."""
    rows = re.findall(r'<tr><td class="id">([^<]*)</td><td>([^<]*)</td>', part)
    return {html.unescape(k): html.unescape(v) for k, v in rows}


def test_the_report_shows_the_margins_and_plots_of_the_linear_loop(run_cli: Cli,
                                                                   tmp_path: Path) -> None:
    page = report_of(run_cli, loop_spec(tmp_path), tmp_path)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.tf([K], DEN))
    assert gm == pytest.approx(6 / K, rel=1e-9)  # the closed form: 3
    part = section(page, "Linear analysis")
    shown = figures(part)
    assert float(shown["gain margin"].split()[0]) == pytest.approx(gm, rel=SHOWN)
    assert float(shown["phase margin"].rstrip("°")) == pytest.approx(pm, rel=SHOWN)
    assert float(shown["phase crossover"].split()[0]) == pytest.approx(wpc, rel=SHOWN)
    assert float(shown["gain crossover"].split()[0]) == pytest.approx(wgc, rel=SHOWN)
    assert "continuous" in part and part.count("<svg") == 1
    # the outcome leads; the linear analysis is among the plots, before the details
    order = [page.index(f">{t}</h2>") for t in ("Outcome", "Linear analysis", "Metrics")]
    assert order == sorted(order) and page.index("Linear analysis") < page.index("<details")


def test_a_sampled_loop_shows_the_discrete_margins(run_cli: Cli, tmp_path: Path) -> None:
    rate = 10.0
    spec = loop_spec(tmp_path, sampling=f"  sampling: {{rate_hz: {rate:g}, method: zoh}}\n",
                     name="sampled")
    part = section(report_of(run_cli, spec, tmp_path), "Linear analysis")
    # the truth: the plant under the hold by scipy's cont2discrete, times the gain
    A, B, C, D = scipy.signal.tf2ss([1.0], DEN)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), 1 / rate, method="zoh")
    gm, pm, *_ = control.stability_margins(
        control.ss2tf(K * control.ss(Ad, Bd, Cd, Dd, 1 / rate)), method="poly")
    shown = figures(part)
    assert "sampled at 10 Hz (zoh), z-domain" in part and part.count("<svg") == 1
    assert float(shown["gain margin"].split()[0]) == pytest.approx(gm, rel=SHOWN)
    assert float(shown["phase margin"].rstrip("°")) == pytest.approx(pm, rel=SHOWN)


@pytest.mark.parametrize(("text", "reason"), [
    # x' = -x + u, u = -|y| with x* = 0: on the kink of |y|
    ("plant:\n  states: {x: 0}\n  outputs: {y: x}\n  dynamics: {x: \"-x + u\"}\n"
     "controller:\n  map: \"-abs(e)\"\n", "x* lies on the kink of"),
    ("plant:\n  states: {x1: 0, x2: 0}\n  inputs: [v1, v2]\n  outputs: {y1: x1, y2: x2}\n"
     "  dynamics: {x1: \"-x1 + v1\", x2: \"-x2 + v2\"}\n"
     "controller: {gain: [[1, 0], [0, 1]]}\n", "margins are computed for loops with one input"),
], ids=["kink", "two-inputs"])
def test_a_loop_without_a_linearization_says_why(run_cli: Cli, tmp_path: Path, text: str,
                                                 reason: str) -> None:
    spec = tmp_path / "nolin.yaml"
    spec.write_text(f"nlverify: 1\nname: nolin\n{text}", encoding="utf-8")
    part = section(report_of(run_cli, spec, tmp_path), "Linear analysis")
    assert "No linear analysis: " in part and reason in " ".join(html.unescape(part).split())
    assert "<svg" not in part and "<table" not in part
