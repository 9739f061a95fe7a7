"""The catalog's results are what they were: every shipped spec's checks, as JSON (the
verdicts, summaries, metrics and evidence that `nlverify check --json` prints and the
store keeps), against tests/golden/catalog/SPEC.json.

A change meant to keep behaviour (a refactor, a rename, a new module) must leave these
identical. A change meant to alter a result regenerates them knowingly:
``NLVERIFY_REGENERATE_GOLDEN=1 python -m pytest tests/test_catalog_golden.py`` and the
diff of tests/golden/catalog/ shows what changed. Solver wall times (the metric names of
``metric_names.WALL_CLOCK``, wherever they appear) are left out; numbers are compared to
1e-9 relative, text exactly.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pytest

from nlverify.checks.metric_names import WALL_CLOCK
from tests.conftest import ROOT, SPECS, catalog_check

GOLDEN = ROOT / "tests" / "golden" / "catalog"
pytestmark = pytest.mark.slow


def _without_times(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _without_times(v) for k, v in value.items() if k not in WALL_CLOCK}
    if isinstance(value, list):
        return [_without_times(v) for v in value]
    return value


def _differences(expected: Any, actual: Any, path: str = "") -> list[str]:
    if isinstance(expected, dict) and isinstance(actual, dict):
        return [d for k in sorted(set(expected) | set(actual))
                for d in _differences(expected.get(k, "<absent>"), actual.get(k, "<absent>"),
                                      f"{path}/{k}")]
    if isinstance(expected, list) and isinstance(actual, list) and len(expected) == len(actual):
        return [d for i, (e, a) in enumerate(zip(expected, actual, strict=True))
                for d in _differences(e, a, f"{path}[{i}]")]
    numbers = (int, float)
    if (isinstance(expected, numbers) and isinstance(actual, numbers)
            and not isinstance(expected, bool) and not isinstance(actual, bool)):
        if math.isclose(expected, actual, rel_tol=1e-9, abs_tol=1e-12):
            return []
    elif expected == actual:
        return []
    return [f"{path}: {str(expected)[:80]} -> {str(actual)[:80]}"]


@pytest.mark.parametrize("spec", sorted(SPECS.glob("*.yaml")), ids=lambda p: p.stem)
def test_catalog_results_are_unchanged(spec: Path) -> None:
    # the session's one run of the spec, which test_montecarlo_catalog also judges
    actual = _without_times(catalog_check(spec)["results"])
    golden = GOLDEN / f"{spec.stem}.json"
    if os.environ.get("NLVERIFY_REGENERATE_GOLDEN"):
        golden.write_text(json.dumps(actual, indent=1, sort_keys=True) + "\n")
    expected = json.loads(golden.read_text())
    assert _differences(expected, actual) == []


def test_the_comparison_sees_a_changed_verdict_and_ignores_wall_times() -> None:
    before = [{"verdict": "proved", "metrics": {"rate": 1.0, "solve_time_s": 0.3}}]
    same = [{"verdict": "proved", "metrics": {"rate": 1.0 + 1e-13, "solve_time_s": 9.0}}]
    changed = [{"verdict": "inconclusive", "metrics": {"rate": 1.0}}]
    assert _differences(_without_times(before), _without_times(same)) == []
    assert _differences(_without_times(before), _without_times(changed)) == [
        "[0]/verdict: proved -> inconclusive"]
