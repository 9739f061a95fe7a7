"""Text output off a terminal (a CI log, a pipe: what ``run_cli`` captures): verdict rows
wrapped at a readable width with every word kept, the title on its own line unpadded;
`rank` says which spec it is on; `results compare` lists what one run lacks apart from
what changed."""

from __future__ import annotations

import json
import re
from pathlib import Path

from rich.cells import cell_len

from tests.conftest import SPECS, Cli, example11_spec

# x' = -k x + u1 with a constant u1 in [-1, 1]: bounded for k > 0, escapes for k < 0
SWEEP = """nlverify: 1
name: NAME
parameters: {k: 1.0}
plant: {states: {x: 0}, inputs: [u], outputs: {y: x}, dynamics: {x: "u"}}
controller: {map: "-k*y"}
disturbances: {u1: {bound: 1.0}}
checks:
  montecarlo:
    samples: 4
    horizon: 2
    optimizer_iterations: 0
    sweep: {parameter: k, values: [1.0, 0.5]}
"""


def test_verdict_rows_wrap_at_120_columns_and_keep_every_word(run_cli: Cli) -> None:
    args = ("check", str(SPECS / "example11.yaml"), "--only", "structure", "--only",
            "incremental", "--no-store")
    code, out, err = run_cli(*args)
    assert code == 0, err
    lines = out.splitlines()
    # in terminal cells: "φ̃" is two code points in one cell
    assert max(cell_len(line) for line in lines) <= 120, max(lines, key=cell_len)
    # the title on its own line, as written, not padded to the table's width
    assert lines[0] == ("example11: Undoing F = (.)^2 with C_P = 1 fails under a constant "
                        "sensor bias")
    _, data, _ = run_cli(*args, "--json")
    cells = " ".join(re.findall(r"│([^│]*)│\s*$", out, re.M))  # the evidence column
    for result in json.loads(data)["checks"]:
        for word in result["summary"].split():
            assert word in cells, (word, result["summary"])


def test_rank_prints_a_line_per_spec_off_a_terminal(run_cli: Cli, tmp_path: Path) -> None:
    paths = []
    for name, k in (("fast", "2.0"), ("slow", "1.0")):
        path = tmp_path / f"{name}.yaml"
        path.write_text(SWEEP.replace("NAME", name).replace("k: 1.0}", f"k: {k}}}"))
        paths.append(str(path))
    code, out, err = run_cli("rank", *paths)
    assert code == 0, err
    assert err.splitlines() == [f"rank: {paths[0]} (0% done)", f"rank: {paths[1]} (50% done)"]
    assert "ranking by k" in out
    code, out, err = run_cli("rank", *paths, "--json")
    assert code == 0 and err == ""  # JSON: nothing but the object


def _two_runs(run_cli: Cli, tmp_path: Path) -> list[str]:
    """Example 11 stored twice: its incremental check, then its structure check (under a
    longer spec name)."""
    ids = []
    for only, name in (("incremental", "ex11"), ("structure", "ex11-structure")):
        spec = tmp_path / f"{name}.yaml"
        spec.write_text(example11_spec(name, checks="[structure, incremental]"))
        code, out, err = run_cli("check", str(spec), "--only", only, "--json")
        assert code in (0, 1, 3), err
        ids.append(json.loads(out)["run_id"])
    return ids


def test_compare_lists_results_missing_in_b_apart_from_changes(run_cli: Cli, tmp_path: Path
                                                               ) -> None:
    a, b = _two_runs(run_cli, tmp_path)
    code, out, err = run_cli("results", "compare", a, b)
    assert code == 0, err
    assert "verdicts that changed" not in out and "every verdict is the same" not in out
    assert re.search(rf"^results missing in B \(run {b}\): incremental:F \(falsified\), "
                     r"incremental:M \(proved\), incremental:theory \(inconclusive\)$", out,
                     re.M), out
    assert re.search(rf"^results only in B \(run {b}\): .*structure:loop \(proved\)", out,
                     re.M), out
    # the metrics of those results come with them, not as changes of their own
    assert "metrics missing in B" not in out and "metrics only in B" not in out
    assert "metrics that changed" not in out


def test_query_aligns_text_left_and_numbers_right(run_cli: Cli, tmp_path: Path) -> None:
    _two_runs(run_cli, tmp_path)
    code, out, err = run_cli("query", "select spec_name, exit_code from runs order by started")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0] == "2 rows"  # the title, not padded
    rows = [line for line in lines if line.startswith("│")]
    assert re.fullmatch(r"│ ex11 {11}│ {9}\d │", rows[0]), rows  # text left, number right
    assert re.fullmatch(r"│ ex11-structure │ {9}\d │", rows[1]), rows


def test_show_evidence_renders_fields_not_json(run_cli: Cli, tmp_path: Path) -> None:
    a, _ = _two_runs(run_cli, tmp_path)
    code, out, err = run_cli("results", "show", a, "--evidence")
    assert code == 0, err
    shown = out[out.index("evidence #0 incremental M:"):].splitlines()
    assert "  kind: growth" in shown
    assert "    growth_form: a polynomial of degree 2" in shown  # F's symbolic part
    assert not any(line.lstrip().startswith("{") for line in shown)
    assert max(cell_len(line) for line in shown) <= 120
    _, data, _ = run_cli("results", "show", a, "--json")
    growth = json.loads(data)["results"][1]["evidence"]  # F, its fitted exponents
    exponents = ", ".join(f"{v:.6g}" for v in growth["table"]["exponents"])
    f = out[out.index("evidence #1 incremental F:"):out.index("evidence #2")]
    assert f"    exponents: {exponents}\n" in f, f
