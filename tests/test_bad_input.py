"""Bad specs through `nlverify check`: exit 2, one line naming file, line and field, no run.

Each case is a catalog spec with one deliberate mistake; the expected line is the line of
the mistake in the mutated text, found by searching for it, not taken from the tool.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import SPECS

EX11 = "example11.yaml"
SAMPLED = "appendixC-discrete-model-follower.yaml"

# (case, spec, text to replace, replacement, field named, message fragment)
CASES = [
    ("unknown-field", EX11, "title:", "titel:", "titel", "did you mean 'title'?"),
    ("missing-field", EX11, "  P: {tf: {num: [1], den: [1, 0]}}\n", "", "plant.P",
     "missing required field 'P'"),
    ("matrix-dimensions", EX11, "P: {tf: {num: [1], den: [1, 0]}}",
     "P: {ss: {A: [[0]], B: [[1], [1]], C: [[1]]}}", "plant.P.ss.B", "B must have 1 rows"),
    ("matrix-columns", EX11, "P: {tf: {num: [1], den: [1, 0]}}",
     "P: {ss: {A: [[0]], B: [[1]], C: [[1, 2]]}}", "plant.P.ss.C", "C must have 1 columns"),
    ("non-numeric-number", EX11, "u1: {bound: 1.0}", "u1: {bound: one}",
     "disturbances.u1.bound", "expected a number"),
    ("non-numeric-coefficient", EX11, "den: [1, 0]", "den: [1, zero]", "plant.P.tf.den[1]",
     "zero"),
    ("attribute-access", EX11, 'F: ["y**2"]', 'F: ["y.real**2"]', "plant.F[0]",
     "attribute access"),
    ("import-call", EX11, 'F: ["y**2"]', "F: [\"__import__('os')\"]", "plant.F[0]",
     "'__import__' is not allowed"),
    ("import-statement", EX11, 'F: ["y**2"]', 'F: ["import os"]', "plant.F[0]",
     "not a valid expression"),
    ("lambda", EX11, 'F: ["y**2"]', 'F: ["(lambda q: q)(y)"]', "plant.F[0]", "lambda"),
    ("subscript", EX11, 'F: ["y**2"]', 'F: ["y[0]**2"]', "plant.F[0]", "subscripts"),
    ("dunder-name", EX11, 'F: ["y**2"]', 'F: ["__builtins__"]', "plant.F[0]",
     "'__builtins__' is not allowed"),
    ("dunder-attribute", EX11, 'F: ["y**2"]', 'F: ["y.__class__"]', "plant.F[0]",
     "attribute access"),
    ("undefined-symbol", EX11, 'F: ["y**2"]', 'F: ["y**2 + zz"]', "plant.F[0]",
     "undefined symbol 'zz'"),
    ("zero-rate", SAMPLED, "rate_hz: 400", "rate_hz: 0", "controller.sampling.rate_hz", "0"),
    ("negative-rate", SAMPLED, "rate_hz: 400", "rate_hz: -400",
     "controller.sampling.rate_hz", "0"),
]


def _runs(db_path: Path) -> int:
    if not db_path.exists():
        return 0
    with sqlite3.connect(db_path) as conn:
        tables = {r[0] for r in conn.execute("select name from sqlite_master")}
        return conn.execute("select count(*) from runs").fetchone()[0] if "runs" in tables \
            else 0


def _write(tmp_path: Path, name: str, spec: str, old: str, new: str) -> tuple[Path, str]:
    text = (SPECS / spec).read_text(encoding="utf-8")
    assert old in text, (spec, old)
    text = text.replace(old, new, 1)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path, text


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize("case,spec,old,new,field,fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_spec_is_one_located_line_exit_2_and_no_run(
        run_cli, db_path: Path, tmp_path: Path, case: str, spec: str, old: str, new: str,
        field: str, fragment: str) -> None:
    path, text = _write(tmp_path, case, spec, old, new)
    code, out, err = run_cli("check", str(path))
    assert code == 2, (out, err)
    assert out == ""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    # The line of the mistake: the replaced text's line; for a removed field the mapping
    # that lacks it (plant:).
    line = _line_of(text, new.strip() or "plant:")
    assert f"{path}:{line}:" in err, (line, err)
    assert f" {field}: " in err, err
    assert fragment in err, err
    assert _runs(db_path) == 0


def test_yaml_syntax_error_names_file_line_and_field_and_adds_no_run(
        run_cli, db_path: Path, tmp_path: Path) -> None:
    path, text = _write(tmp_path, "syntax", EX11, "P: {tf: {num: [1], den: [1, 0]}}",
                        "P: {tf: {num: [1], den: [1, 0]}")
    code, out, err = run_cli("check", str(path))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "YAML syntax error" in err, err
    # The parser notices the unclosed brace at the next key, one line further down.
    line = _line_of(text, "den: [1, 0]}")
    assert any(f"{path}:{n}:" in err for n in (line, line + 1)), err
    assert ": plant.P" in err and "YAML syntax error" in err, err  # the field it was in
    assert _runs(db_path) == 0


def test_bad_spec_under_json_is_one_object_with_file_line_field(
        run_cli, db_path: Path, tmp_path: Path) -> None:
    import json

    path, text = _write(tmp_path, "undefined", EX11, 'F: ["y**2"]', 'F: ["y**2 + zz"]')
    code, out, err = run_cli("check", str(path), "--json")
    assert code == 2
    data = json.loads(out)
    assert data["file"] == str(path)
    assert data["line"] == _line_of(text, "zz")
    assert data["field"] == "plant.F[0]"
    assert _runs(db_path) == 0


def test_bad_spec_after_a_good_run_leaves_only_the_good_run(
        run_cli, db_path: Path, tmp_path: Path) -> None:
    code, _, _ = run_cli("check", str(SPECS / EX11), "--only", "structure")
    assert code == 0
    assert _runs(db_path) == 1
    path, _ = _write(tmp_path, "lambda", EX11, 'F: ["y**2"]', 'F: ["(lambda q: q)(y)"]')
    code, _, _ = run_cli("check", str(path))
    assert code == 2
    assert _runs(db_path) == 1


def test_bad_check_options_are_refused_before_scipy_is_imported(tmp_path: Path) -> None:
    # Check options are validated before the model is built, and the check modules import
    # scipy only where they compute: a mistyped option answers without paying for scipy.
    text = (SPECS / EX11).read_text().replace(
        "checks: [structure, incremental, lyapunov, montecarlo]",
        "checks: {incremental: {}, lyapunov: {}, montecarlo: {samples: 1.5}}")
    assert "samples: 1.5" in text
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    probe = ("import sys\nfrom nlverify.cli import main\ntry:\n    main(['validate', "
             f"{str(path)!r}])\nexcept SystemExit as exc:\n    assert exc.code == 2\n"
             "assert not any(m.startswith('scipy') for m in sys.modules), 'scipy imported'\n")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert "checks.montecarlo.samples: expected an integer" in result.stderr
