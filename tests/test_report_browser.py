"""HTML reports opened in headless Chromium: each renders with no console message (the
page's Content-Security-Policy turns any script or outside load into one), its plots are
in the rendered DOM, a screenshot is saved; spec text renders as text, never as markup."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tests.browser import chromium, load, measure
from tests.conftest import SPECS, example11_spec

pytestmark = pytest.mark.slow

SEARCH = "{montecarlo: {samples: 21, horizon: 5, optimizer_iterations: 1, keep_cases: 4}}"
XSS = "<script>alert(1)</script>"


def _cli(*args: str) -> dict[str, object]:
    from nlverify.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        main([*args, "--json"])
    return json.loads(out.getvalue())  # type: ignore[no-any-return]


def _certificate_run(db: str) -> str:
    """A stored run with a quadratic certificate of x1' = x2, x2' = -2 x1 - 3 x2: P from
    A'P + PA = -I (scipy), V-dot = -|x|^2 sampled on a grid of the region."""
    from scipy.linalg import solve_continuous_lyapunov

    from nlverify.evidence import CertificateEvidence
    from nlverify.store.db import RunRecord, Store, now
    from nlverify.verdicts import CheckResult, Outcome, Verdict

    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    P = solve_continuous_lyapunov(A.T, -np.eye(2))
    grid = np.array([(a, b) for a in np.linspace(-2, 2, 9) for b in np.linspace(-2, 2, 9)])
    samples = [[a, b, -(a * a + b * b)] for a, b in grid]
    evidence = CertificateEvidence(method="lyapunov_equation", states=["x1", "x2"],
                                   V="x' P x", P=P.tolist(), level=1.0,
                                   region={"x1": [-2.0, 2.0], "x2": [-2.0, 2.0]},
                                   solver="scipy", status="solved", samples=samples)
    result = CheckResult("lyapunov", "loop", Verdict.PROVED, "V = x'Px decreases", {},
                         evidence)
    text = example11_spec("certified")
    import hashlib

    record = RunRecord.of(spec_hash=hashlib.sha256(text.encode()).hexdigest(),
                          spec_name="certified", spec_text=text, spec_path="certified.yaml",
                          command="nlverify check certified.yaml", started=now(),
                          finished=now(), outcome=Outcome.PASSED, seed=0, results=[result],
                          overrides={}, resolved={})
    store = Store.open(db)
    try:
        return store.write_run(record, [result])
    finally:
        store.close()


def _campaign(db: str, folder: Path) -> None:
    """Two specs x two scenarios stored as one campaign, both expected falsified: the wide
    bound is (green cells showing falsified), the narrow one is not (red cells showing
    no_counterexample)."""
    from nlverify.app.check import check_spec  # noqa: F401 - the app layer is importable
    from nlverify.pipeline import prepare, run_prepared, store_run
    from nlverify.store.db import now
    from nlverify.verdicts import Verdict, judge

    for name, bound in (("wide", "1.0"), ("narrow", "0.2")):
        spec = folder / f"{name}.yaml"
        spec.write_text(example11_spec(f"ex11-{name}", checks=SEARCH, u2_bound=bound))
        for overrides in ((), (("u1.bound", 0.5),)):
            prepared = prepare(str(spec), overrides)
            started = now()
            results = run_prepared(prepared)
            outcome, expectations = judge(results, {"montecarlo": Verdict.FALSIFIED})
            store_run(db, prepared, results, outcome, expectations, command="test",
                      started=started, campaign_id="nightly")


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    chromium()  # skip at once (saying why) when no browser can be had
    folder = tmp_path_factory.mktemp("reports")
    db = str(folder / "runs.db")
    hostile = folder / "hostile.yaml"
    hostile.write_text(example11_spec("hostile", header=f'title: "{XSS}"\n',
                                      checks="[structure]"))
    search = folder / "search.yaml"
    search.write_text(example11_spec("ex11-search", checks=SEARCH))
    sweep = folder / "sweep.yaml"
    sweep.write_text((SPECS / "appendixA-model-follower.yaml").read_text().replace(
        "values: [1.0, 1.005, 1.01, 1.05, 1.1, 1.25, 1.5, 2.0, 2.5, 3.0]",
        "values: [1.0, 2.0, 3.0]"))
    runs = {"hostile": _cli("check", str(hostile), "--db", db)["run_id"],
            "search": _cli("check", str(search), "--db", db)["run_id"],
            "growth": _cli("incremental", str(SPECS / "example11.yaml"), "--db", db)["run_id"],
            "sweep": _cli("check", str(sweep), "--only", "montecarlo", "--db", db)["run_id"],
            "lambda": _cli("lambda", str(SPECS / "sec241-lambda.yaml"), "--db", db)["run_id"],
            "certificate": _certificate_run(db)}
    _campaign(db, folder)
    out: dict[str, Path] = {}
    for key, run_id in runs.items():
        out[key] = Path(str(_cli("report", str(run_id), "--db", db, "-o",
                                 str(folder / "html" / f"run-{run_id}.html"))["path"]))
    out["campaign"] = Path(str(_cli("report", "--campaign", "nightly", "--db", db, "-o",
                                    str(folder / "html" / "campaign-nightly.html"))["path"]))
    out["index"] = Path(str(_cli("report", "--index", "--db", db, "-o",
                                 str(folder / "html" / "index.html"))["path"]))
    return out


# Plots each report must show, as titles that matplotlib keeps beside its paths.
PLOTS = {"search": ["y(t): Monte Carlo envelope", "disturbance of the worst case"],
         "growth": ["F: growth of ω(δ, R)"],
         "sweep": ["sweep over theta_hat (x: the point fails)",
                   "worst violation margin of the search (≥ 1: fails)", "1: fails above"],
         "certificate": ["Lyapunov certificate: level set and V̇ samples"],
         "lambda": ["program: convex–concave iterations"],
         "campaign": [], "index": [], "hostile": []}


@pytest.mark.parametrize("key", list(PLOTS))
def test_report_renders_in_chromium(reports: dict[str, Path], key: str,
                                    tmp_path: Path) -> None:
    page = reports[key]
    shot = tmp_path / f"{key}.png"
    loaded = load(page, shot)
    assert loaded.console == []  # no error, no blocked script or outside load
    assert shot.stat().st_size > 10_000  # a rendered page, not a blank one
    assert "<script" not in loaded.dom.lower()
    assert loaded.dom.count("<svg") == len(re.findall(r"<svg", page.read_text()))
    texts = set(re.findall(r"<!-- (.*?) -->", loaded.dom))
    for title in PLOTS[key]:
        assert title in texts, (title, sorted(texts)[:20])


def test_a_diverging_worst_case_is_marked_on_a_linear_axis(reports: dict[str, Path]) -> None:
    """Example 11's worst case escapes to |y| = 1e6 while the band stays within a few
    units: the axis keeps the band's range and marks where the worst case leaves it."""
    texts = re.findall(r"<!-- (.*?) -->", reports["search"].read_text())
    marks = [t for t in texts if t.startswith("worst case leaves the axes at t = ")]
    assert len(marks) == 1, texts
    found = re.search(r"reaches y = (\S+)\)", marks[0])
    assert found and abs(float(found.group(1))) > 1e5  # the escape, by its size


def test_hostile_title_is_text(reports: dict[str, Path], tmp_path: Path) -> None:
    loaded = load(reports["hostile"], tmp_path / "hostile.png")
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in loaded.dom
    assert "<script>" not in loaded.dom and loaded.console == []


def test_campaign_matrix_and_index_links(reports: dict[str, Path]) -> None:
    html = reports["campaign"].read_text()
    assert "nightly: 2/4 as expected" in html
    matrix = html[html.index("Spec × scenario"):html.index("</table>",
                                                           html.index("Spec × scenario"))]
    assert "u1.bound=0.5" in matrix and "nominal" in matrix
    for spec, cell in (("ex11-wide", '"verdict held">falsified (expected falsified)<'),
                       ("ex11-narrow",
                        '"verdict not-held">no_counterexample (expected falsified)<')):
        row = matrix[matrix.index(f'<td class="id">{spec}</td>'):]
        row = row[:row.index("</tr>")]
        assert row.count(cell) == 2, row
    index = reports["index"].read_text()
    for page in reports.values():
        if page.name.startswith("run-"):
            assert f'href="{page.name}"' in index
    assert 'href="campaign-nightly.html"' in index


# Every table cell's words, measured: a word broken across lines has two boxes, and no cell
# is narrower than its longest word (its content box holds the word's box, to the pixel).
BROKEN_WORDS = """[...document.querySelectorAll('td, th')].flatMap(td => {
  const style = getComputedStyle(td);
  // clientWidth: inside the (collapsed, shared) borders, rounded to a whole pixel
  const inner = td.clientWidth - parseFloat(style.paddingLeft)
    - parseFloat(style.paddingRight);
  const walker = document.createTreeWalker(td, NodeFilter.SHOW_TEXT);
  const out = [];
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    for (const m of node.data.matchAll(/\\S+/g)) {
      const range = document.createRange();
      range.setStart(node, m.index);
      range.setEnd(node, m.index + m[0].length);
      const boxes = range.getClientRects();
      const width = range.getBoundingClientRect().width;
      if (boxes.length !== 1 || width > inner + 1)
        out.push([m[0], boxes.length, width, inner]);
    }
  }
  return out;
})"""

# The page's parts in reading order, with their top edge and whether they are open.
PARTS = """[...document.querySelectorAll('section')].map(s => {
  const head = s.querySelector('h2, summary');
  const details = s.querySelector('details');
  return [head.textContent, head.getBoundingClientRect().top,
          details ? details.open : true];
})"""

# The campaign matrix: each verdict cell's text and background colour.
COLOURS = """[...document.querySelectorAll('section')[0].querySelectorAll('td.verdict')]
  .map(td => [td.textContent, getComputedStyle(td).backgroundColor])"""


@pytest.mark.parametrize("key", ["search", "sweep", "certificate", "lambda", "campaign",
                                 "index"])
def test_no_word_is_broken_in_a_table_cell(reports: dict[str, Path], key: str,
                                           tmp_path: Path) -> None:
    assert measure(reports[key], BROKEN_WORDS, tmp_path) == []


@pytest.mark.parametrize("key", ["search", "sweep", "growth", "certificate", "lambda"])
def test_the_outcome_leads_and_the_options_come_last_collapsed(
        reports: dict[str, Path], key: str, tmp_path: Path) -> None:
    parts = measure(reports[key], PARTS, tmp_path)
    assert isinstance(parts, list)
    titles = [p[0] for p in parts]
    tops = [p[1] for p in parts]
    assert titles[0] == "Outcome" and titles[-3:] == ["Run details", "Options", "Spec"]
    assert tops == sorted(tops) and tops[0] < 200  # drawn in that order, the answer on top
    assert [p[2] for p in parts[-3:]] == [False, False, False]  # reference: collapsed
    html = reports[key].read_text()
    # the headline says the design verdict and the expectations before any plot
    head = html.index('class="headline">design: ')
    assert head < html.find("<svg") or "<svg" not in html


def test_campaign_cells_are_coloured_by_the_expectation(reports: dict[str, Path],
                                                        tmp_path: Path) -> None:
    cells = measure(reports["campaign"], COLOURS, tmp_path)
    assert isinstance(cells, list) and len(cells) == 4
    green, red = "rgb(218, 251, 225)", "rgb(255, 235, 233)"
    for text, colour in cells:
        # falsified as expected: green; no counterexample where falsified was expected: red
        assert colour == (green if text.startswith("falsified") else red), (text, colour)
