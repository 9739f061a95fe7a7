"""Every check declares the metrics it can produce (nlverify/checks/metric_names.py), and a
campaign threshold on a metric its entry's checks cannot produce is refused while planning.

The declarations are checked against what the checks do produce: every metric of the
catalog's golden results (tests/golden/catalog, every shipped spec's checks) and of a
bisection run here must match its check's declaration, and so must every metric key the
modules that build a check's results write literally or as an f-string (which covers the
branches no catalog spec reaches), so a declaration narrower than its check fails here
rather than refusing a valid threshold.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

from nlverify.campaign.model import load_campaign_file
from nlverify.campaign.plan import plan_campaign
from nlverify.checks.metric_names import (
    DECLARED,
    WALL_CLOCK,
    MetricNames,
    design_metrics,
    unknown_metric,
)
from nlverify.checks.registry import load_all
from nlverify.errors import SpecError
from nlverify.spec.load import load_spec_file
from tests.conftest import ROOT, SPECS
from tests.test_campaign_run import SPEC

GOLDEN = ROOT / "tests" / "golden" / "catalog"

# A first-order loop y' = -y + u, u = -k y: one closed-loop pole at -(1 + k).
LINEAR = """nlverify: 1
name: lin
parameters: {k: 1.0}
plant:
  states: {y: 0}
  inputs: [u]
  outputs: {y: y}
  dynamics: {y: "-y + u"}
controller:
  map: "-k*y"
disturbances:
  u2: {dynamics: "-u2", initial_bound: 1.0}
checks:
  structure:
  montecarlo: {samples: 4, horizon: 2, optimizer_iterations: 1, optimizer_population: 2,
               sweep: {parameter: k, values: [1.0, 2.0]}}
"""


def _campaign(folder: Path, metrics: list[str], checks: str = "[structure]") -> Path:
    (folder / "lin.yaml").write_text(LINEAR)
    path = folder / "camp.yaml"
    path.write_text("nlverify: 1\ncampaign: metrics\nspecs:\n  - path: lin.yaml\n"
                    f"    checks: {checks}\n    grid: {{axes: {{k: [1.0, 3.0]}}}}\n"
                    f"    metrics: {json.dumps(metrics)}\n")
    return path


# The modules that write each check's metrics (keys of dicts bound to these names, of
# with_metrics/update calls and of the metrics given to a result).
SOURCES = {
    "structure": ["checks/structure.py"],
    "montecarlo": ["checks/montecarlo.py", "falsify/adaptive.py"],
    "lambda": ["checks/lambda_program.py"],
    "requirements": ["checks/requirements.py"],
    "harmonics": ["checks/harmonics.py"],
    "incremental": ["checks/incremental.py", "analysis/dynamic_verdict.py",
                    "analysis/map_verdict.py", "analysis/unimodular.py", "analysis/theory.py"],
    "lyapunov": ["checks/lyapunov.py", *sorted(
        str(p.relative_to(ROOT / "nlverify"))
        for p in (ROOT / "nlverify" / "certify" / "kinds").glob("*.py"))],
}
METRIC_DICTS = {"metrics", "bounds", "figures", "tracking"}
RESULT_MAKERS = {"CheckResult", "Finding", "result", "_result"}


def _written_keys(tree: ast.AST) -> set[str | tuple[str, ...]]:
    """Literal keys as strings, f-string keys as their literal parts."""
    found: set[str | tuple[str, ...]] = set()

    def key(node: ast.expr | None) -> None:
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            found.add(node.value)
        elif isinstance(node, ast.JoinedStr):
            parts, text = [], ""
            for value in node.values:
                if isinstance(value, ast.Constant):
                    text += str(value.value)
                else:
                    parts.append(text)
                    text = ""
            found.add((*parts, text))

    def keys_of(node: ast.expr) -> None:
        if isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values, strict=True):
                key(k) if k is not None else keys_of(v)  # None: a ** unpacking
        elif isinstance(node, ast.DictComp):
            key(node.key)
            pairs = node.generators[0].iter  # {k: v for k, v in (("name", value), ...)}
            for pair in pairs.elts if isinstance(pairs, ast.Tuple | ast.List) else []:
                key(pair.elts[0] if isinstance(pair, ast.Tuple) and pair.elts else None)
        elif isinstance(node, ast.BinOp):  # {**a} | {...}
            keys_of(node.left)
            keys_of(node.right)

    def metric_dict(node: ast.expr) -> bool:
        return isinstance(node, ast.Name) and node.id in METRIC_DICTS

    for node in ast.walk(tree):
        if isinstance(node, ast.Assign | ast.AnnAssign | ast.AugAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for t in target.elts if isinstance(target, ast.Tuple) else [target]:
                    if metric_dict(t) and node.value is not None:
                        keys_of(node.value)
                    elif isinstance(t, ast.Subscript) and metric_dict(t.value):
                        key(t.slice)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and (
                node.func.attr == "with_metrics"
                or node.func.attr == "update" and metric_dict(node.func.value)):
            found.update(kw.arg for kw in node.keywords if kw.arg)
            for arg in [*node.args, *(kw.value for kw in node.keywords if kw.arg is None)]:
                keys_of(arg)
        elif isinstance(node, ast.Call) and getattr(node.func, "id", None) in RESULT_MAKERS:
            for arg in [*node.args, *(kw.value for kw in node.keywords
                                      if kw.arg == "metrics")]:
                keys_of(arg)
    return found


def _skeleton(family: str) -> tuple[str, ...]:
    return tuple(re.split(r"\{[^}]*\}", family))


def test_every_registered_check_declares_its_metrics() -> None:
    assert set(DECLARED) == set(load_all()) == set(SOURCES)


@pytest.mark.parametrize("check", sorted(SOURCES))
def test_every_metric_key_in_the_source_is_declared(check: str) -> None:
    declared = DECLARED[check]
    skeletons = {_skeleton(f) for f in declared.families}
    written = set().union(*(_written_keys(ast.parse((ROOT / "nlverify" / f).read_text()))
                            for f in SOURCES[check]))
    undeclared = {k for k in written if (k not in skeletons if isinstance(k, tuple)
                                         else not declared.matches(k, {}))}
    assert len(written) >= 4 and not undeclared


def test_every_seconds_metric_written_in_the_source_is_declared_wall_clock() -> None:
    # A metric in seconds of the machine differs between any two runs: comparisons of
    # stored results (goldens, the campaign bench) must know it. Seconds of the design
    # (an escape time) are named without the "_s" suffix.
    written = set().union(*(_written_keys(ast.parse((ROOT / "nlverify" / f).read_text()))
                            for files in SOURCES.values() for f in files))
    seconds = {k for k in written if isinstance(k, str) and k.endswith("_s")}
    assert "solve_time_s" in seconds and seconds <= WALL_CLOCK
    assert design_metrics({"solve_time_s": 0.4, "rate": 1.0}) == {"rate": 1.0}


@pytest.mark.parametrize("golden", sorted(GOLDEN.glob("*.json")), ids=lambda p: p.stem)
def test_every_golden_metric_matches_its_checks_declaration(golden: Path) -> None:
    options = load_spec_file(SPECS / f"{golden.stem}.yaml").spec.check_options()
    results = json.loads(golden.read_text())
    undeclared = [(r["check"], r["target"], m) for r in results for m in r["metrics"]
                  if not DECLARED[r["check"]].matches(m, options.get(r["check"], {}))]
    assert results and not undeclared


def test_bisection_metrics_match_the_declaration(run_cli, tmp_path: Path) -> None:
    # the cubic loop escapes from u2(0) beyond about 1.6: both signs falsify
    spec = tmp_path / "cubic.yaml"
    spec.write_text(SPEC[:SPEC.index("checks:")] + (
        "checks:\n  montecarlo: {samples: 2, horizon: 5, optimizer_iterations: 1,\n"
        "               optimizer_population: 2,\n"
        "               bisect: {channel: u2, max_amplitude: 20, tolerance: 1}}\n"))
    code, out, err = run_cli("check", str(spec), "--json", "--db", str(tmp_path / "r.db"))
    results = json.loads(out)["checks"]
    options = load_spec_file(spec).spec.check_options()["montecarlo"]
    assert {r["target"] for r in results} == {"loop", "bisect:u2-", "bisect:u2+"}, out + err
    assert all(r["verdict"] == "falsified" for r in results), out
    assert all(DECLARED["montecarlo"].matches(m, options)
               for r in results for m in r["metrics"])


def test_families_are_typed_and_option_bound() -> None:
    names = MetricNames.of("failures", "pole{index}_re", "kept_{kind}",
                           "{option:sweep.parameter}", "{name}0_max")
    sweep = {"sweep": {"parameter": "theta_hat", "values": [1.0]}}
    assert names.matches("pole12_re", {}) and not names.matches("pole0_re", {})
    assert not names.matches("polex_re", {}) and not names.matches("pole1_re2", {})
    assert names.matches("kept_escape", {}) and not names.matches("kept_nothing", {})
    assert names.matches("theta_hat", sweep) and not names.matches("theta_hat", {})
    assert names.matches("u20_max", {}) and not names.matches("u2_max", {})
    assert "theta_hat" in names.listed(sweep)
    hint = unknown_metric("failure", names, {})
    assert hint is not None and hint.startswith("did you mean 'failures'?")


def test_a_threshold_on_a_metric_no_check_produces_is_refused_with_nothing_written(
        run_cli, tmp_path: Path) -> None:
    path = _campaign(tmp_path, ["structure.pole1_re < -1",
                                "montecarlo.worst_final_eror < 0.1"],
                     checks="[structure, montecarlo]")
    before = {p.name for p in tmp_path.iterdir()}
    code, _, err = run_cli("campaign", str(path), "--db", str(tmp_path / "r.db"))
    assert code == 2 and err.strip().count("\n") == 0, err
    assert "specs[0].metrics[1]" in err and "produces no metric 'worst_final_eror'" in err
    assert "did you mean 'worst_final_error'?" in err
    for existing in ("failures", "kept_{kind}", "k", "first_failing"):  # k: the sweep's
        assert f" {existing}," in err or err.rstrip().endswith(f" {existing})"), existing
    assert {p.name for p in tmp_path.iterdir()} == before


def test_a_sweep_metric_needs_the_sweep(tmp_path: Path) -> None:
    path = _campaign(tmp_path, ["montecarlo.k <= 2"], checks="[montecarlo]")
    plan_campaign(load_campaign_file(str(path)))  # the spec sweeps k
    (tmp_path / "lin.yaml").write_text(LINEAR.replace(
        ",\n               sweep: {parameter: k, values: [1.0, 2.0]}", ""))
    with pytest.raises(SpecError, match="produces no metric 'k'"):
        plan_campaign(load_campaign_file(str(path)))


def test_thresholds_on_templated_metrics_are_accepted_and_judged(run_cli, tmp_path: Path
                                                                 ) -> None:
    # the loop's one pole is -(1 + k): -2 at k = 1, -4 at k = 3 (its states: y and the
    # disturbance's u2, which is not a pole of the loop)
    path = _campaign(tmp_path, ["structure.pole1_re <= -2", "structure.pole1_im == 0",
                                "structure:loop.n_states == 2"])
    code, out, err = run_cli("campaign", str(path), "--db", str(tmp_path / "r.db"),
                             "--executor", "serial", "--json")
    assert code == 0, out + err
    cases = json.loads(out)["cases"]
    assert len(cases) == 2 and all(t["held"] for c in cases for t in c["thresholds"])
