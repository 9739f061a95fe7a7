"""The Python API (nlverify.check, certify, simulate, results, result, query) as a notebook
calls it.

Its runs are compared with what the CLI stores and prints for the same spec, its numbers
with closed forms (the linearization's eigenvalues) and with scipy's solve_ivp at rtol 1e-12.
"""

from __future__ import annotations

import html
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import nlverify
from nlverify.errors import SpecError, UsageError
from tests.conftest import ROOT, Cli

pytestmark = pytest.mark.usefixtures("kernel_cache")

K = 3.0  # the gain set by the tests, over the spec's k: 2
# A damped pendulum x1'' = -sin(x1) - 0.5 x1' + u under u = u1 + k (r - (y + u2)), r = 0
SPEC = """\
nlverify: 1
name: api-pendulum
parameters: {k: 2.0}
plant:
  states: {x1: 1.0, x2: 0.0}
  inputs: [u]
  outputs: {y: x1}
  dynamics: {x1: "x2", x2: "-sin(x1) - 0.5*x2 + u"}
controller:
  map: ["k*e"]
disturbances:
  u1: {bound: 0.1}
  u2: {bound: 0.1}
checks:
  structure:
  lyapunov: {certificates: [linearization]}
expect: {lyapunov: proved}
"""


@pytest.fixture
def spec(tmp_path: Path) -> str:
    path = tmp_path / "pendulum.yaml"
    path.write_text(SPEC)
    return str(path)


def _pendulum(u1: float, u2: float, k: float = K):
    def f(t: float, x: np.ndarray) -> list[float]:
        return [x[1], -np.sin(x[0]) - 0.5 * x[1] + u1 - k * (x[0] + u2)]
    return f


def test_import_is_cheap_and_the_api_comes_on_first_use(tmp_path: Path, spec: str) -> None:
    db = tmp_path / "sub.db"
    code = ("import sys, nlverify\n"
            "heavy = [m for m in ('nlverify.api', 'numpy', 'scipy', 'sympy') if m in sys.modules]\n"
            "run = nlverify.check(sys.argv[1], set={'k': 3}, only='structure')\n"
            "print(heavy, type(run).__name__, run.run_id, 'check' in dir(nlverify))\n")
    env = {**os.environ, "NLVERIFY_DB": str(db), "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", code, spec], capture_output=True,
                          text=True, env=env, cwd=tmp_path, check=False, timeout=300)
    assert done.returncode == 0, done.stderr
    heavy, name, run_id, listed = done.stdout.split(maxsplit=3)
    assert (heavy, name, listed.strip()) == ("[]", "Run", "True")
    # stored in $NLVERIFY_DB, the CLI's database, with the call as its command
    [stored] = nlverify.results(db=str(db))
    assert stored.id == run_id and stored.command.startswith("nlverify.check(")
    assert stored.overrides == {"k": 3.0}
    with pytest.raises(AttributeError, match="no attribute 'chek'"):
        nlverify.chek  # noqa: B018


def test_check_returns_the_run_the_cli_stores_and_prints(db_path: Path, spec: str,
                                                         run_cli: Cli) -> None:
    run = nlverify.check(spec, set={"k": K})
    assert isinstance(run, nlverify.Run) and run.run_id is not None
    assert run.db == str(db_path)  # $NLVERIFY_DB, as the CLI
    # the linearization at 0: x'' + 0.5 x' + (1 + k) x = 0, spectral abscissa -0.25
    jacobian = np.array([[0.0, 1.0], [-1.0 - K, -0.5]])
    abscissa = max(np.linalg.eigvals(jacobian).real)
    linear = run.metrics["lyapunov:linearization"]
    np.testing.assert_allclose(linear["spectral_abscissa"], abscissa, rtol=1e-9)
    assert type(run.evidence["lyapunov:linearization"]).__name__ == "CertificateEvidence"
    assert run.design_verdict == "proved" and run.exit_code == 0
    # --set changed the design: the expectations are not judged, as on the command line
    assert run.expectations == [] and "not judged" in run.headline

    code, out, _ = run_cli("results", "show", run.run_id, "--json")
    shown = json.loads(out)
    assert code == 0 and shown["run"]["overrides"] == {"k": K}
    assert shown["results"] == [r.to_json() for r in run.results]
    assert run.stored().design_verdict == shown["run"]["design_verdict"] == "proved"

    code, out, _ = run_cli("check", spec, "--set", f"k={K}", "--json", "--no-store")
    printed = json.loads(out)
    assert code == run.exit_code
    assert [(c["check"], c["target"], c["verdict"], c["summary"]) for c in printed["checks"]] \
        == [(r.check, r.target, str(r.verdict), r.summary) for r in run.results]
    assert printed["headline"] == run.headline


def test_the_store_is_chosen_or_not_written(tmp_path: Path, db_path: Path, spec: str) -> None:
    other = tmp_path / "other.db"
    unstored = nlverify.check(spec, only="structure", store=False)
    assert unstored.run_id is None and unstored.db is None and not db_path.exists()
    with pytest.raises(UsageError, match="not stored"):
        unstored.stored()
    stored = nlverify.check(Path(spec), only="structure", db=other)
    assert not db_path.exists()
    assert [r.id for r in nlverify.results(db=str(other))] == [stored.run_id]
    assert stored.to_json()["checks"] == unstored.to_json()["checks"]


def test_bad_input_raises_the_commands_error_with_its_message(db_path: Path, spec: str,
                                                              run_cli: Cli) -> None:
    with pytest.raises(UsageError) as caught:
        nlverify.check(spec, set={"k": float("nan")})
    _, _, err = run_cli("check", spec, "--set", "k=nan")
    assert str(caught.value) in err and "finite" in str(caught.value)
    with pytest.raises(UsageError) as caught:
        nlverify.check(spec, only="lyapnuov")
    code, _, err = run_cli("check", spec, "--only", "lyapnuov")
    assert code == 2 and str(caught.value) in err
    with pytest.raises(UsageError, match="--option sets an option of the --only check"):
        nlverify.check(spec, options={"samples": 10})
    broken = Path(spec).with_name("broken.yaml")
    broken.write_text(SPEC.replace("map:", "mapp:"))
    with pytest.raises(SpecError) as located:
        nlverify.check(str(broken))
    assert located.value.location.line == 10
    with pytest.raises(UsageError, match="no such certificate"):
        nlverify.certify(spec, certificates=["lyapunov_of_dreams"])
    assert not db_path.exists()  # nothing was written


def test_certify_runs_the_lyapunov_check_as_the_command_does(db_path: Path, spec: str,
                                                            run_cli: Cli) -> None:
    import nlverify.certify.registry  # binds the subpackage nlverify.certify, callable

    run = nlverify.certify(spec, certificates=["linearization"], set={"k": 2})
    assert run.stored().command == \
        f"nlverify.certify({spec!r}, set={{'k': 2}}, certificates=('linearization',))"
    assert {r.check for r in run.results} == {"lyapunov"}
    assert str(run.results[0].verdict) == "proved"
    # the spec as written (k = 2): the expectation is judged and held
    assert [(e.key, e.met) for e in run.expectations] == [("lyapunov", True)]
    np.testing.assert_allclose(run.metrics["lyapunov:linearization"]["spectral_abscissa"],
                               -0.25, rtol=1e-9)
    code, out, _ = run_cli("certify", spec, "--certificate", "linearization", "--json",
                           "--no-store")
    assert code == run.exit_code == 0
    assert [(c["target"], c["verdict"]) for c in json.loads(out)["checks"]] == \
        [(r.target, str(r.verdict)) for r in run.results]


def test_simulate_returns_the_trajectories_that_solve_ivp_computes(spec: str,
                                                                   run_cli: Cli) -> None:
    sim = nlverify.simulate(Path(spec), set={"k": np.float64(K)}, horizon=5.0)
    assert isinstance(sim, nlverify.Simulation)
    assert (sim.state_names, sim.output_names, sim.input_names) == (("x1", "x2"), ("y",),
                                                                   ("u",))
    assert sim.t.shape == (5001,) and sim.x.shape == (5001, 2) and sim.y.shape == (5001, 1)
    exact = solve_ivp(_pendulum(0.0, 0.0), (0.0, 5.0), [1.0, 0.0], t_eval=sim.t,
                      method="DOP853", rtol=1e-12, atol=1e-12)
    # the fast engine is RK4 at dt = 1e-3: a global error of order 1e-11 here
    np.testing.assert_allclose(sim.x, exact.y.T, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sim.y[:, 0], sim.x[:, 0], rtol=0, atol=0)
    np.testing.assert_allclose(sim.u[:, 0], -K * sim.x[:, 0], rtol=0, atol=1e-12)

    # constant disturbances: each trajectory's own offsets on u1 and u2
    biased = nlverify.simulate(spec, set={"k": K}, horizon=5.0, disturbance="constant",
                               n=2, seed=1)
    assert len(biased.traces) == 2
    for k, trace in enumerate(biased.traces):
        u1, u2 = biased.run.disturbance.case(k)["params"]["offset"]
        assert abs(u1) <= 0.1 and abs(u2) <= 0.1 and (u1, u2) != (0.0, 0.0)
        exact = solve_ivp(_pendulum(u1, u2), (0.0, 5.0), [1.0, 0.0], t_eval=trace.t,
                          method="DOP853", rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(trace.x, exact.y.T, rtol=0, atol=1e-8)
        sup = np.abs(trace.x).max(axis=0)
        np.testing.assert_allclose(list(biased.metrics[k]["sup_state"].values()), sup,
                                   rtol=1e-9)
    code, out, _ = run_cli("simulate", spec, "--set", f"k={K}", "--horizon", "5",
                           "--disturbance", "constant", "-n", "2", "--seed", "1", "--json")
    assert code == 0
    assert [t["sup_state"] for t in json.loads(out)["trajectories"]] == \
        [m["sup_state"] for m in biased.metrics]


def test_results_query_the_runs_the_cli_lists(db_path: Path, spec: str, run_cli: Cli) -> None:
    first = nlverify.check(spec, only="structure")
    second = nlverify.check(spec, set={"k": K})
    listed = nlverify.results(spec="api-pendulum")
    code, out, _ = run_cli("results", "list", "--json")
    assert code == 0
    assert [r.id for r in listed] == [r["id"] for r in json.loads(out)["runs"]] == \
        [first.run_id, second.run_id]
    assert [r.id for r in nlverify.results(limit=1)] == [second.run_id]
    assert nlverify.results(spec="no-such-spec") == []
    detail = nlverify.result(second.run_id[:6])
    assert detail.run.id == second.run_id and detail.spec_text == SPEC
    with pytest.raises(UsageError, match="--verdict maybe"):
        nlverify.results(verdict="maybe")
    found = nlverify.query("select id, json_extract(overrides, '$.k') from runs "
                           "where spec_name = ? order by started", ["api-pendulum"])
    code, out, _ = run_cli("query", "select id, json_extract(overrides, '$.k') from runs "
                           "where spec_name = ? order by started", "-p", "api-pendulum",
                           "--json")
    assert found.rows == [(first.run_id, None), (second.run_id, K)]
    assert found.to_json() == json.loads(out)
    with pytest.raises(UsageError, match="read-only"):
        nlverify.query("delete from runs")


def _without_times(page: str) -> str:
    """The page but for when it was generated and its SVG element ids (salted per plot
    drawn in the process: nlverify/report/plots.py), quoted plainly or as &quot;."""
    page = re.sub(r"(?<=[\"#;])[a-z][0-9a-f]{10}(?=[\"&)])", "ID", page)
    return re.sub(r"\d{4}-\d\d-\d\dT[\d:.]+\+00:00", "TIME", page)


def test_a_run_renders_its_report_inline(db_path: Path, tmp_path: Path, spec: str,
                                         run_cli: Cli) -> None:
    run = nlverify.check(spec, set={"k": K})
    framed = run._repr_html_()
    match = re.fullmatch(r'<iframe srcdoc="([^"]*)" style="[^"]*"></iframe>', framed)
    assert match is not None  # the document is escaped whole into the frame
    page = html.unescape(match[1])
    out = tmp_path / "run.html"
    code, _, _ = run_cli("report", run.run_id, "-o", str(out))
    assert code == 0
    # the report the CLI writes of the stored run, but for the time it was generated
    assert _without_times(page) == _without_times(out.read_text())
    assert "api-pendulum" in page and "linearization" in page
    # a run not stored renders from the run itself
    unstored = nlverify.check(spec, set={"k": K}, store=False)
    page = html.unescape(unstored._repr_html_())
    assert "linearization" in page and "(not stored)" in page


@pytest.mark.slow
def test_jupyter_shows_the_report_and_a_browser_reads_it_whole(db_path: Path, tmp_path: Path,
                                                               spec: str) -> None:
    formatters = pytest.importorskip("IPython.core.formatters")
    from tests.browser import load

    hostile = Path(spec).with_name("hostile.yaml")  # a title that would leave the frame
    hostile.write_text(SPEC.replace("name: api-pendulum\n", "name: api-pendulum\ntitle: "
                                    "'\" onload=\"alert(1)\" <script>alert(2)</script> &amp;'\n"))
    run = nlverify.check(str(hostile), only="structure")
    shown, _ = formatters.DisplayFormatter().format(run)  # what Jupyter calls
    assert _without_times(shown["text/html"]) == _without_times(run._repr_html_())
    assert shown["text/plain"].startswith(f"<nlverify.Run {run.run_id}: design: ")
    notebook = tmp_path / "notebook.html"
    notebook.write_text(f"<!doctype html><html><body><div class='output'>{shown['text/html']}"
                        "</div></body></html>")
    loaded = load(notebook, tmp_path / "notebook.png")
    assert loaded.console == []  # nothing ran: no alert, no blocked script
    [frame] = re.findall(r'<iframe srcdoc="([^"]*)"', loaded.dom)
    # the browser parsed the attribute into the very report, hostile title as text
    assert _without_times(html.unescape(frame)) == _without_times(run.report_html())
    assert "&lt;script&gt;alert(2)&lt;/script&gt;" in html.unescape(frame)
