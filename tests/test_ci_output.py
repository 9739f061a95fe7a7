"""Output that survives a CI log: rounded replay tables, distinct stored cases, a progress
bar that moves within a stage."""

from __future__ import annotations

import json
import re
from pathlib import Path

from tests.conftest import SPECS, Cli, stored_results


def test_stored_cases_are_distinct_and_replay_prints_rounded_numbers(
        run_cli: Cli, db_path: Path) -> None:
    # 40 samples of the spec's 200 (as the catalog campaign runs it): still many cases
    code, out, err = run_cli("check", str(SPECS / "example11.yaml"), "--only", "montecarlo",
                             "--option", "samples=40", "--json")
    assert code == 0, err  # falsified, as the spec expects
    run_id = json.loads(out)["run_id"]
    (loop,) = stored_results(db_path, run_id, "montecarlo")
    cases = loop["evidence"]["cases"]  # type: ignore[index]
    signals = [json.dumps([c["disturbance"]["params"], c["x0"]], sort_keys=True)
               for c in cases]
    assert len(cases) > 1 and len(set(signals)) == len(signals)
    code, out, err = run_cli("replay", run_id[:6], "--case", "0")
    assert code == 0, err
    row = next(line for line in out.splitlines() if line.startswith("│ 0 "))
    cells = [c.strip() for c in row.strip("│").split("│")]
    # escape time, sup |x|, r(T) - y(T): at most 6 significant digits, or – when missing
    for text in cells[4:7]:
        if text != "–":
            float(text)  # a number
            digits = re.sub(r"\D", "", text.split("e")[0]).lstrip("0")
            assert len(digits) <= 6, text
    assert "None" not in out and "nan" not in out


def test_progress_moves_within_the_random_stage_and_the_optimizer() -> None:
    from nlverify.falsify.options import MonteCarloOptions
    from nlverify.falsify.search import run_search
    from nlverify.model.build import build_system
    from nlverify.spec.load import load_spec_file

    loaded = load_spec_file(str(SPECS / "example11.yaml"))
    options = MonteCarloOptions.model_validate({"samples": 70, "horizon": 5})
    seen: list[tuple[str, float]] = []
    run_search(build_system(loaded), options, 0,
                 progress=lambda message, fraction: seen.append((message, fraction)))
    fractions = [f for _, f in seen]
    assert fractions == sorted(fractions) and fractions[-1] <= 1.0
    random = {f for m, f in seen if m.startswith("montecarlo: random stage")}
    optimizer = {f for m, f in seen if m.startswith("montecarlo: optimizer")}
    # one step per disturbance family (7) within the random stage, one per generation
    assert len([f for f in random if 0 < f < 0.4]) >= 6
    assert len([f for f in optimizer if 0.5 < f < 0.95]) >= options.optimizer_iterations
