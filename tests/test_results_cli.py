"""`nlverify results list | show | compare | schema` and `nlverify report` on a store
written by real runs (two specs, a --set variant, falsified and clean searches)."""

from __future__ import annotations

import contextlib
import io
import json
import re
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import SPECS, Cli, example11_spec

# A short search of Example 11: falsified for |u2| <= 1 (constant u2 <= -0.5 diverges),
# no counterexample for |u2| <= 0.2.
SEARCH = "{montecarlo: {samples: 21, horizon: 5, optimizer_iterations: 1, keep_cases: 4}}"


def _run(*args: str) -> dict[str, object]:
    from nlverify.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        main([*args, "--json"])
    return json.loads(out.getvalue())  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The database and the ids of its runs."""
    folder = tmp_path_factory.mktemp("store")
    db = str(folder / "runs.db")
    wide = folder / "search.yaml"
    wide.write_text(example11_spec("ex11-search", checks=SEARCH))
    narrow = folder / "search-narrow.yaml"
    narrow.write_text(example11_spec("ex11-search", checks=SEARCH, u2_bound="0.2"))
    ids = {"structure": _run("check", str(SPECS / "example11.yaml"), "--only", "structure",
                             "--db", db)["run_id"],
           "variant": _run("check", str(SPECS / "example11.yaml"), "--only", "structure",
                           "--set", "u2.bound=0.2", "--db", db)["run_id"],
           "falsified": _run("check", str(wide), "--db", db)["run_id"],
           "clean": _run("check", str(narrow), "--db", db)["run_id"]}
    return {"db": db, **{k: str(v) for k, v in ids.items()}}


def test_list_filters_and_json(run_cli: Cli, store: dict[str, str]) -> None:
    db = store["db"]
    code, out, _ = run_cli("results", "list", "--db", db, "--json")
    assert code == 0
    runs = json.loads(out)["runs"]
    assert [r["id"] for r in runs] == [store[k] for k in ("structure", "variant",
                                                          "falsified", "clean")]
    code, out, _ = run_cli("results", "list", "--db", db, "--verdict", "falsified", "--json")
    assert [r["id"] for r in json.loads(out)["runs"]] == [store["falsified"]]
    code, out, _ = run_cli("results", "list", "--db", db, "--spec", "ex11-search", "--limit",
                           "1", "--json")
    assert [r["id"] for r in json.loads(out)["runs"]] == [store["clean"]]
    code, out, _ = run_cli("results", "list", "--db", db, "--since", "1d", "--json")
    assert len(json.loads(out)["runs"]) == 4
    code, out, _ = run_cli("results", "list", "--db", db, "--since", "2999-01-01")
    assert code == 0 and "no runs match" in out
    code, out, _ = run_cli("results", "list", "--db", db)
    assert code == 0 and all(store[k] in out for k in ("structure", "falsified"))
    for bad in (("--verdict", "maybe"), ("--since", "last week")):
        code, _, err = run_cli("results", "list", "--db", db, *bad)
        assert code == 2 and bad[0] in err


def test_show_describes_counterexamples_that_replay(run_cli: Cli, store: dict[str, str]
                                                    ) -> None:
    db, run_id = store["db"], store["falsified"]
    code, out, err = run_cli("results", "show", run_id[:5], "--db", db, "--json")
    assert code == 0, err
    detail = json.loads(out)
    assert detail["run"]["id"] == run_id and detail["results"][0]["verdict"] == "falsified"
    cases = detail["counterexamples"]
    evidence = detail["results"][0]["evidence"]
    assert len(cases) == len(evidence["cases"]) >= 1
    for number, (shown, stored) in enumerate(zip(cases, evidence["cases"], strict=True)):
        assert shown["number"] == number
        assert shown["replay"] == f"nlverify replay {run_id} --case {number}"
        params = stored["disturbance"]["params"]
        if set(params) == {"offset"}:  # a constant bias: each channel's value, exactly
            for name, value in zip(("u1", "u2"), params["offset"], strict=True):
                assert shown["channels"][name] == (
                    "0" if value == 0 else f"constant {value + 0.0:.6g}")
    # the numbers are replay's: replaying case K reproduces the metrics shown for K
    last = len(cases) - 1
    code, out, _ = run_cli("replay", run_id, "--case", str(last), "--db", db, "--json")
    assert code == 0
    (again,) = json.loads(out)["cases"]
    assert again["case"] == last and again["replayed"] == cases[last]["metrics"]
    code, out, _ = run_cli("results", "show", run_id, "--db", db, "--evidence")
    assert code == 0 and "counterexamples" in out and f"--case {last}" in out
    assert "\n  kind: search\n" in out  # the evidence rendered field by field, not JSON


def test_show_refuses_unknown_runs(run_cli: Cli, store: dict[str, str], tmp_path: Path
                                   ) -> None:
    code, _, err = run_cli("results", "show", "zzzz", "--db", store["db"])
    assert code == 2 and "no run 'zzzz'" in err
    code, _, err = run_cli("results", "show", "abc", "--db", str(tmp_path / "none.db"))
    assert code == 2 and "no results database" in err
    assert not (tmp_path / "none.db").exists()


def test_compare_overrides_options_and_spec_diff(run_cli: Cli, store: dict[str, str]
                                                 ) -> None:
    db = store["db"]
    code, out, _ = run_cli("results", "compare", store["structure"], store["variant"],
                           "--db", db, "--json")
    assert code == 0
    cmp = json.loads(out)
    assert cmp["overrides"] == [{"what": "u2.bound", "before": None, "after": 0.2}]
    assert cmp["spec_diff"] == [] and cmp["verdicts"] == []
    code, out, _ = run_cli("results", "compare", store["falsified"][:6],
                           store["clean"][:6], "--db", db, "--json")
    cmp = json.loads(out)
    assert {"what": "montecarlo:loop", "before": "falsified",
            "after": "no_counterexample"} in cmp["verdicts"]
    assert "-  u2: {bound: 1.0}" in cmp["spec_diff"] and \
        "+  u2: {bound: 0.2}" in cmp["spec_diff"]
    failures = next(m for m in cmp["metrics"] if m["what"] == "montecarlo:loop failures")
    assert failures["after"] == 0 and failures["delta"] == -failures["before"]
    code, out, _ = run_cli("results", "compare", store["falsified"], store["clean"],
                           "--db", db)
    assert code == 0 and "spec text changed" in out and "verdicts that changed" in out


def test_schema_documents_every_column_and_its_examples_run(run_cli: Cli,
                                                            store: dict[str, str]) -> None:
    from nlverify.evidence import EVIDENCE_KINDS

    db = store["db"]
    code, out, _ = run_cli("results", "schema", "--json")
    assert code == 0
    schema = json.loads(out)
    with sqlite3.connect(db) as conn:
        for table in ("meta", "specs", "runs", "check_results"):
            columns = [row[1] for row in conn.execute(f"pragma table_info({table})")]
            described = schema["tables"][table]["columns"]
            assert [c["name"] for c in described] == columns
            assert all(c["description"] for c in described), table
    assert set(schema["evidence_kinds"]) == set(EVIDENCE_KINDS)
    examples = {e["title"]: e["sql"] for e in schema["examples"]}
    assert len(examples) == 3
    failed, cases, changed = examples.values()
    code, out, err = run_cli("query", failed, "--db", db, "--json")
    assert code == 0, err
    assert [r["spec_name"] for r in json.loads(out)["rows"]] == ["ex11-search"]
    code, out, _ = run_cli("query", cases, "-p", store["falsified"][:6], "--db", db, "--json")
    rows = json.loads(out)["rows"]
    code, shown, _ = run_cli("results", "show", store["falsified"], "--db", db, "--json")
    assert [r["number"] for r in rows] == [c["number"]
                                           for c in json.loads(shown)["counterexamples"]]
    code, out, _ = run_cli("query", changed, "-p", store["falsified"], "-p", store["clean"],
                           "--db", db, "--json")
    assert json.loads(out)["rows"] == [{"check_name": "montecarlo", "target": "loop",
                                        "before": "falsified", "after": "no_counterexample"}]
    code, out, _ = run_cli("results", "schema")
    assert code == 0 and "check_results" in out and "json_each" in out


def test_report_of_a_run_and_the_index(run_cli: Cli, store: dict[str, str], tmp_path: Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    db = store["db"]
    code, out, err = run_cli("report", store["falsified"][:7], "--db", db, "--json")
    assert code == 0, err
    written = json.loads(out)
    page = tmp_path / "reports" / f"run-{store['falsified']}.html"
    assert written["path"] == str(Path("reports") / page.name) and page.is_file()
    html = page.read_text()
    assert html.count("<svg") == written["plots"] >= 1
    assert "Monte Carlo search: loop" in html and "Spec" in html
    assert not re.search(r"(src|href)=\"(https?:)?//", html)  # nothing from the network
    code, out, _ = run_cli("report", "--index", "--db", db)
    index = (tmp_path / "reports" / "index.html").read_text()
    assert code == 0 and f'href="run-{store["falsified"]}.html"' in index
    assert f'href="run-{store["clean"]}.html"' not in index  # no report of it yet
    assert all(store[k] in index for k in ("structure", "variant", "clean"))
    for bad, message in ((("report", "--db", db), "one of RUN"),
                         (("report", store["clean"], "--index", "--db", db), "one of RUN"),
                         (("report", store["clean"], "-o", "x.txt", "--db", db), "HTML"),
                         (("report", "--campaign", "none", "--db", db),
                          "no campaign with this id")):
        code, _, err = run_cli(*bad)
        assert code == 2 and message in err, (bad, err)


def test_envelope_band_holds_the_sampled_outputs() -> None:
    """The re-simulated envelope of Example 11 with |u2| <= 0.2 (stable, no escape):
    every sample stays finite, the nominal trace is y = 0 (zero disturbance, y(0) = 0)."""
    from nlverify.falsify.options import MonteCarloOptions
    from nlverify.report.envelope import envelope
    from nlverify.units import built_system

    _, system = built_system(example11_spec("e", u2_bound="0.2"), "<e>")
    options = MonteCarloOptions.model_validate({"samples": 10, "horizon": 2})
    drawn = envelope(system, options, 0, None)
    assert drawn.samples.shape == (10, len(drawn.t)) and np.isfinite(drawn.samples).all()
    assert drawn.nominal is not None and np.all(drawn.nominal == 0.0)
    assert drawn.t[0] == 0.0 and drawn.t[-1] == pytest.approx(2.0, abs=0.01)


def test_the_docs_show_the_tested_example_queries() -> None:
    from nlverify.store.queries import EXAMPLES
    from tests.conftest import ROOT

    page = (ROOT / "docs" / "reports.md").read_text()
    for title, sql in EXAMPLES:
        assert f"-- {title}\n{sql};\n" in page, title


def test_envelope_worst_trace_ends_at_the_stored_escape_time() -> None:
    """The worst stored case of Example 11 (|u2| <= 1) re-simulated for the report: its
    trace stops where the stored metrics say the trajectory escaped (to within the
    thinned trace's spacing), and its disturbance is the stored constant."""
    from nlverify.falsify.options import MonteCarloOptions
    from nlverify.falsify.search import run_search
    from nlverify.report.envelope import envelope
    from nlverify.units import built_system

    _, system = built_system(example11_spec("e"), "<e>")
    options = MonteCarloOptions.model_validate({"samples": 14, "horizon": 5,
                                                "optimizer_iterations": 1})
    worst = run_search(system, options, 0).kept[0]
    drawn = envelope(system, options, 0, worst, trajectories=7)
    assert drawn.worst is not None and drawn.disturbance is not None
    escape = worst.metrics.escape_time
    assert np.isfinite(escape)
    times = drawn.worst[0]
    assert times[-1] <= escape + 1e-9 and escape - times[-1] <= 2 * (times[1] - times[0])
    if set(worst.disturbance.params) == {"offset"}:
        np.testing.assert_array_equal(drawn.disturbance[1],
                                      np.tile(worst.disturbance.params["offset"],
                                              (len(times), 1)))


def test_report_of_a_run_whose_spec_no_longer_builds(run_cli: Cli, store: dict[str, str],
                                                     tmp_path: Path) -> None:
    """A spec text stored by another version that this one refuses: the report is still
    written, saying why it has no envelope."""
    import shutil

    db = tmp_path / "copy.db"
    shutil.copy(store["db"], db)
    with sqlite3.connect(db) as conn:
        conn.execute("update specs set text = replace(text, 'y**2', 'nosuch(y)')")
    out_file = tmp_path / "r.html"
    code, _, err = run_cli("report", store["falsified"], "--db", str(db), "-o",
                           str(out_file))
    assert code == 0, err
    html = out_file.read_text()
    assert "No envelope:" in html and "nosuch" in html and "Monte Carlo search" in html


def test_results_alone_prints_its_help(run_cli: Cli) -> None:
    code, out, err = run_cli("results")
    assert code == 0 and err == ""
    assert all(name in out for name in ("list", "show", "compare", "schema"))
