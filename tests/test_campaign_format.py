"""Campaign files: validation with located errors (exit 2, nothing written), planning
(grids, keys, seeds, expectations) and the JSON Schema. No check is run here."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from nlverify.campaign.model import load_campaign_file, parse_threshold
from nlverify.campaign.plan import plan_campaign, unit_seed
from nlverify.spec.yamlsafe import load_yaml
from tests.conftest import ROOT, SPECS

CAMPAIGNS = sorted((ROOT / "campaigns").glob("*.yaml"))


def campaign_text(body: str, *, spec: str = "example2-observer-cubic.yaml") -> str:
    return (f"nlverify: 1\ncampaign: t\nseed: 5\nspecs:\n  - path: {SPECS / spec}\n" + body)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def line_of(text: str, fragment: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


GRID = "    grid: {axes: {beta: [1.0, 2.0]}}\n"

# (case, body after the path line, text on the line named, field, message fragment)
BAD = [
    ("unknown-field", "    chekcs: [montecarlo]\n", "chekcs", "specs[0].chekcs",
     "did you mean 'checks'?"),
    ("unknown-check", "    checks: [montecarol]\n", "montecarol", "specs[0].checks[0]",
     "did you mean 'montecarlo'?"),
    ("axis-not-a-parameter", "    grid: {axes: {gamma: [1.0]}}\n", "gamma",
     "specs[0].grid.axes.gamma", "not a parameter of the spec"),
    ("parameter-value-word", "    grid: {axes: {beta: [one]}}\n", "beta",
     "specs[0].grid.axes.beta", "takes a number"),
    ("set-axis-refused", "    grid: {axes: {u2.bound: [-1.0]}}\n", "u2.bound",
     "specs[0].grid.axes.u2.bound", "--set u2.bound=-1"),
    ("option-axis-refused", "    grid: {axes: {montecarlo.samples: [0]}}\n", "samples",
     "specs[0].grid.axes.montecarlo.samples", "at least 1"),
    ("option-refused", "    options: {montecarlo: {samples: 2.5}}\n", "samples",
     "specs[0].options.montecarlo.samples", "integer"),
    ("zip-lengths", "    grid: {mode: zip, axes: {beta: [1.0, 2.0], alpha: [1.0]}}\n",
     "zip", "specs[0].grid", "equal length"),
    ("threshold-syntax", "    metrics: [\"montecarlo.samples ~ 3\"]\n", "metrics",
     "specs[0].metrics[0]", "not a threshold"),
    ("threshold-of-check-not-run", "    checks: [structure]\n    metrics: "
     "[\"montecarlo.samples >= 3\"]\n", "metrics", "specs[0].metrics[0]",
     "which this entry does not run"),
    ("expect-of-check-not-run", "    checks: [structure]\n    expect: {montecarlo: "
     "falsified}\n", "expect", "specs[0].expect.montecarlo", "which this entry does not run"),
    ("when-off-the-grid", GRID + "    scenarios:\n      - when: {beta: 1.5}\n"
     "        expect: {montecarlo: falsified}\n", "when", "specs[0].scenarios[0].when",
     "matches no scenario"),
    ("bad-verdict", "    expect: {montecarlo: fails}\n", "fails", "specs[0].expect.montecarlo",
     "'proved'"),
    ("range-step", "    grid: {axes: {beta: {start: 1, stop: 2, step: 0}}}\n", "beta",
     "specs[0].grid.axes.beta", "step > 0"),
    ("twice", "  - path: " + str(SPECS / "example2-observer-cubic.yaml") + "\n", "path",
     "specs[1].path", "planned twice"),
]


@pytest.mark.parametrize(("case", "body", "fragment", "field", "message"), BAD,
                         ids=[c[0] for c in BAD])
def test_bad_campaign_is_one_located_line_exit_2_nothing_written(
        run_cli, tmp_path: Path, db_path: Path, case: str, body: str, fragment: str,
        field: str, message: str) -> None:
    text = campaign_text(body)
    path = write(tmp_path, text)
    code, out, err = run_cli("campaign", str(path))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    # the second entry (line 6) plans a case the first already does
    expected_line = line_of(text, fragment) if case != "twice" else 6
    assert f"{path}:{expected_line}:" in lines[0], lines[0]
    assert f" {field}: " in lines[0] and message in lines[0], lines[0]
    assert not db_path.exists()


def test_path_matching_nothing_and_a_non_campaign_are_refused(run_cli, tmp_path: Path,
                                                              db_path: Path) -> None:
    path = write(tmp_path, "nlverify: 1\ncampaign: t\nspecs:\n  - path: nowhere/*.yaml\n")
    code, _, err = run_cli("campaign", str(path))
    assert code == 2 and f"{path}:4:" in err and "matches no file" in err
    code, _, err = run_cli("campaign", str(SPECS / "example11.yaml"))
    assert code == 2 and "not a campaign file" in err
    assert not db_path.exists()


def test_scheduler_needs_dask_and_resume_needs_a_known_campaign(run_cli, tmp_path: Path
                                                               ) -> None:
    path = write(tmp_path, campaign_text("    checks: [structure]\n"))
    code, _, err = run_cli("campaign", str(path), "--scheduler", "tcp://127.0.0.1:1")
    assert code == 2 and "--executor dask" in err
    code, _, err = run_cli("campaign", str(path), "--resume", "feedfacecafe")
    assert code == 2 and "no such campaign" in err


def test_cross_and_zip_grids_and_per_scenario_expectations(tmp_path: Path) -> None:
    text = campaign_text(
        "    checks: [structure, montecarlo]\n"
        "    grid: {axes: {beta: [1.0, 2.0], montecarlo.samples: [3, 4, 5]}}\n"
        "    expect: {structure: proved}\n"
        "    metrics: [\"montecarlo:loop.samples >= 3\"]\n"
        "    scenarios:\n      - when: {beta: 2.0}\n"
        "        expect: {montecarlo: no_counterexample}\n")
    plan = plan_campaign(load_campaign_file(write(tmp_path, text)))
    assert len(plan.cases) == 6 and len(plan.units) == 12  # 2 x 3 cases, 2 checks each
    first = plan.cases[0]
    assert first.id == "example2-observer-cubic[beta=1,montecarlo.samples=3]"
    assert dict(first.units[0].work.overrides) == {"beta": 1.0}
    assert first.units[1].work.options["samples"] == 3
    assert first.units[1].work.options["bisect"]["channel"] == "u2"  # the spec's, kept
    assert dict(first.expect) == {"structure": "proved"}
    assert dict(plan.cases[3].expect) == {"structure": "proved",
                                          "montecarlo": "no_counterexample"}
    assert [t.text for t in first.thresholds] == ["montecarlo:loop.samples >= 3"]
    zipped = campaign_text("    grid: {mode: zip, axes: {beta: [1.0, 2.0], alpha: [3.0, "
                           "4.0]}}\n")
    plan = plan_campaign(load_campaign_file(write(tmp_path, zipped)))
    assert [dict(c.scenario) for c in plan.cases] == [{"beta": 1.0, "alpha": 3.0},
                                                      {"beta": 2.0, "alpha": 4.0}]


def test_range_is_exact_on_its_grid(tmp_path: Path) -> None:
    text = campaign_text("    grid: {axes: {beta: {start: 1.0, stop: 4.5, step: 0.05}}}\n")
    plan = plan_campaign(load_campaign_file(write(tmp_path, text)))
    values = [dict(c.scenario)["beta"] for c in plan.cases]
    np.testing.assert_allclose(values, 1.0 + 0.05 * np.arange(71), rtol=0, atol=1e-12)
    assert values[-1] == 4.5 and values[1] == 1.05  # the decimal values, not 1.0500000001


def test_keys_and_seeds_are_deterministic_and_follow_the_spec_text(tmp_path: Path) -> None:
    text = campaign_text(GRID)
    one = plan_campaign(load_campaign_file(write(tmp_path, text)))
    two = plan_campaign(load_campaign_file(write(tmp_path, text + "title: renamed\n")))
    assert [u.key for u in one.units] == [u.key for u in two.units]
    assert [u.work.seed for u in one.units] == [u.work.seed for u in two.units]
    assert len({u.key for u in one.units}) == len(one.units)
    assert len({u.work.seed for u in one.units}) == len(one.units)
    # the seed is SeedSequence([campaign seed, case key, check]): a reseeded campaign differs
    case = one.cases[0]
    reseeded = unit_seed(6, case.key, "montecarlo")
    assert reseeded != case.units[1].work.seed == unit_seed(5, case.key, "montecarlo")
    assert 0 <= reseeded < 2**63
    spec_copy = tmp_path / "spec.yaml"
    spec_copy.write_text((SPECS / "example2-observer-cubic.yaml").read_text() + "# edited\n")
    edited = plan_campaign(load_campaign_file(write(tmp_path, text.replace(
        str(SPECS / "example2-observer-cubic.yaml"), str(spec_copy)))))
    assert not {u.key for u in edited.units} & {u.key for u in one.units}


def test_thresholds_parse_without_evaluation() -> None:
    t = parse_threshold("montecarlo:bisect:u2+.threshold <= 1.64")
    assert (t.check, t.target, t.metric, t.op, t.value) == ("montecarlo", "bisect:u2+",
                                                           "threshold", "<=", 1.64)
    assert t.holds(1.62) and not t.holds(1.65)
    t = parse_threshold("montecarlo:theta_hat=1.05.failures == 0")
    assert (t.target, t.metric) == ("theta_hat=1.05", "failures")
    for bad in ("montecarlo.samples < __import__('os')", "samples < 3", "a.b < inf"):
        with pytest.raises(ValueError, match="not a threshold|finite"):
            parse_threshold(bad)


@pytest.mark.parametrize("path", CAMPAIGNS, ids=[p.name for p in CAMPAIGNS])
def test_shipped_campaigns_plan_and_validate_against_the_schema(run_cli, path: Path) -> None:
    code, out, _ = run_cli("schema", "campaign")
    assert code == 0
    schema = json.loads(out)
    jsonschema.Draft202012Validator.check_schema(schema)
    tree, _ = load_yaml(path.read_bytes(), str(path))
    jsonschema.validate(tree, schema)
    plan = plan_campaign(load_campaign_file(path))
    assert plan.cases and all(c.units for c in plan.cases)


def test_sensitivity_grid_is_fine_enough() -> None:
    plan = plan_campaign(load_campaign_file(ROOT / "campaigns" / "appendixA-sensitivity.yaml"))
    by_spec: dict[str, list[float]] = {}
    for case in plan.cases:
        by_spec.setdefault(case.spec_name, []).append(dict(case.scenario)["theta_hat"])
    assert len(by_spec) == 4
    for values in by_spec.values():
        steps = np.diff(sorted(values))
        assert min(values) == 1.0 and max(values) >= 4.5 and steps.max() <= 0.05 + 1e-12


def test_catalog_campaign_covers_every_catalog_spec_with_expectations() -> None:
    plan = plan_campaign(load_campaign_file(ROOT / "campaigns" / "report-catalog.yaml"))
    files = {Path(c.spec_file).resolve() for c in plan.cases}
    assert files == {p.resolve() for p in SPECS.glob("*.yaml")}
    with_montecarlo = [c for c in plan.cases if any(u.work.check == "montecarlo"
                                                    for u in c.units)]
    assert all(any(k.startswith("montecarlo") for k in c.expect) for c in with_montecarlo)


def test_chunks_split_the_random_cases_and_share_the_seed(tmp_path: Path) -> None:
    text = campaign_text("    checks: [montecarlo]\n    options: {montecarlo: {samples: 25}}\n"
                         "    chunk: 10\n")
    (case,) = plan_campaign(load_campaign_file(write(tmp_path, text))).cases
    assert [u.work.index_range for u in case.units] == [(0, 10), (10, 20), (20, 25)]
    assert len({u.work.seed for u in case.units}) == 1
    assert len({u.key for u in case.units}) == 3


def test_plain_progress_line_has_units_failures_and_eta() -> None:
    from nlverify.campaign.run import ProgressState
    from nlverify.render.progress import progress_line

    # 4 units in this session in 8 s (one was stored before): 2 s each, 5 left
    state = ProgressState(done=5, total=10, failures=1, elapsed=8.0, done_before=1)
    assert state.eta == 10.0
    assert progress_line(state) == ("campaign: 5/10 units done, 1 failing, 0:08 elapsed, "
                                    "ETA 0:10")
    assert ProgressState(1, 10, 0, 3.0, done_before=1).eta is None  # nothing run yet


def test_limits_follow_the_grid_order_and_unexpected_report_judges_only_expectations(
        tmp_path: Path) -> None:
    from nlverify.campaign.judge import judge_case, limits
    from nlverify.verdicts import CheckResult, Verdict

    text = campaign_text("    checks: [montecarlo]\n    unexpected: report\n    expect: {}\n"
                         "    grid: {axes: {beta: [1.0, 1.5, 2.0, 3.0]}}\n    scenarios:\n"
                         "      - when: {beta: 2.0}\n        expect: {montecarlo: falsified}\n")
    plan = plan_campaign(load_campaign_file(write(tmp_path, text)))
    passed = [True, True, False, True]  # made-up verdicts: this tests the bookkeeping
    outcomes = []
    for case, ok in zip(plan.cases, passed, strict=True):
        verdict = Verdict.NO_COUNTEREXAMPLE if ok else Verdict.FALSIFIED
        result = CheckResult("montecarlo", "loop", verdict, "")
        outcomes.append(judge_case(case, [("run", [result])], [], [], 1.0))
    assert [o.status for o in outcomes] == ["passed"] * 4  # only beta = 2 is judged
    (limit,) = limits(outcomes)
    assert (limit.passing_up_to, limit.first_failing) == (1.5, 2.0)
    assert limit.passing == "1 to 1.5, 3"
