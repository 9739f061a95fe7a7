"""The ground the commands stand on: typed evidence, stored runs, work units, layering."""

from __future__ import annotations

import ast
import json
import pickle
import shutil
import sqlite3
import types
import typing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from nlverify.errors import UsageError
from nlverify.evidence import EVIDENCE_KINDS, Evidence
from nlverify.pipeline import prepare, units_of
from nlverify.store.db import Store
from nlverify.units import WorkUnit, run_unit
from nlverify.verdicts import CheckResult, Verdict
from tests.conftest import ROOT, SPECS, CliResult, example11_spec

PACKAGE = ROOT / "nlverify"
V1_DATABASE = ROOT / "tests" / "data" / "schema-v1.sqlite3"  # written by the schema-1 code

# ---------------------------------------------------------------------------------------
# Typed evidence: every kind round-trips exactly through its stored JSON.

_json_leaf = st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.text(max_size=8) \
    | st.floats(allow_nan=False, allow_infinity=False)
_json = st.recursive(_json_leaf, lambda inner: st.lists(inner, max_size=3)
                     | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=8)
_float = st.floats(allow_nan=False) | st.sampled_from([float("inf"), float("-inf")])


def _strategy(annotation: Any) -> st.SearchStrategy[Any]:
    """Values for a field of an evidence model, from its type annotation."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        base = args[0]
        if base is float:
            return _float  # Number: ±inf stored as "inf"/"-inf"
        return _json.filter(lambda v: isinstance(v, dict)) if base == dict[str, Any] else _json
    if origin in (typing.Union, types.UnionType):
        return st.one_of(*(_strategy(a) for a in args))
    if origin is typing.Literal:
        return st.sampled_from(args)
    if origin is list:
        return st.lists(_strategy(args[0]), max_size=3)
    if origin is dict:
        return st.dictionaries(st.text(max_size=5), _strategy(args[1]), max_size=3)
    if annotation is type(None):
        return st.none()
    if annotation is float:
        return st.floats(allow_nan=False, allow_infinity=False)
    if annotation is Any:
        return _json
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return st.fixed_dictionaries({n: _strategy(f.annotation)
                                      for n, f in annotation.model_fields.items()}
                                     ).map(lambda d: annotation(**d))
    return st.from_type(annotation)


@pytest.mark.parametrize("kind", sorted(EVIDENCE_KINDS))
def test_every_evidence_kind_round_trips_exactly_through_json(kind: str) -> None:
    cls = EVIDENCE_KINDS[kind]
    fields = {n: _strategy(f.annotation) for n, f in cls.model_fields.items() if n != "kind"}

    @settings(max_examples=40, deadline=None)
    @given(st.fixed_dictionaries(fields))
    def round_trip(values: dict[str, Any]) -> None:
        evidence = cls(**values)
        stored = json.loads(json.dumps(evidence.to_json()))  # as the store keeps it
        back = Evidence.from_json(stored)
        assert type(back) is cls and back.kind == kind
        assert back == evidence
        assert back.to_json() == evidence.to_json()

    round_trip()


def test_a_check_result_round_trips_with_its_typed_evidence() -> None:
    from nlverify.evidence import SweepEvidence, SweepPoint

    result = CheckResult("montecarlo", "sweep:k", Verdict.FALSIFIED, "fails at k = 3",
                         {"points": 2, "first_failing": 3.0, "worst": float("inf")},
                         SweepEvidence(parameter="k", points=[
                             SweepPoint(value=1.0, verdict="no_counterexample", summary="ok"),
                             SweepPoint(value=3.0, verdict="falsified", summary="no")],
                             passing=1.0, first_failing=3.0))
    data = json.loads(json.dumps(result.to_json()))
    assert data["metrics"] == {"points": 2, "first_failing": 3.0, "worst": "inf"}
    assert CheckResult.from_json(data) == result
    with pytest.raises(AttributeError):
        result.verdict = Verdict.PROVED  # type: ignore[misc]


def test_an_unknown_evidence_kind_is_refused_with_the_known_ones() -> None:
    with pytest.raises(ValueError, match="unknown evidence kind 'nope'.*growth"):
        Evidence.from_json({"kind": "nope"})


def test_every_kind_is_documented(tmp_path: Path) -> None:
    page = (ROOT / "docs" / "evidence.md").read_text()
    for kind, cls in EVIDENCE_KINDS.items():
        assert f"`{kind}`" in page, f"docs/evidence.md does not document the kind {kind}"
        for name in cls.model_fields:
            assert f"`{name}`" in page, f"docs/evidence.md: {kind}.{name} undocumented"


# ---------------------------------------------------------------------------------------
# What a run was: overrides, resolved options, design verdict and expectations apart.


def _run_row(db_path: Path, run_id: str) -> dict[str, Any]:
    with sqlite3.connect(db_path) as conn:
        conn.row_factory = sqlite3.Row
        return dict(conn.execute("select * from runs where id = ?", [run_id]).fetchone())


def _run_id(out: str) -> str:
    return out.split("\nrun ")[1].split()[0]


def test_a_run_stores_its_overrides_resolved_options_and_both_verdicts(
        run_cli: Callable[..., CliResult], db_path: Path, tmp_path: Path) -> None:
    spec = tmp_path / "ex11.yaml"
    spec.write_text(example11_spec(
        "ex11-mc", checks="{structure: null, montecarlo: {samples: 20, adversarial: false}}",
        tail="expect: {montecarlo: falsified}\n"))
    code, out, _ = run_cli("check", str(spec))
    assert code == 0  # the design fails, as the spec expects
    row = _run_row(db_path, _run_id(out))
    assert row["design_verdict"] == "falsified" and row["expectations_met"] == 1
    resolved = json.loads(row["resolved"])["checks"]
    assert resolved["montecarlo"]["samples"] == 20
    assert resolved["montecarlo"]["horizon"] == 20.0  # a default, filled in
    assert resolved["montecarlo"]["state_bound"] == 1e6
    assert resolved["structure"]["radius"] == 100.0
    assert json.loads(row["overrides"]) == {}
    # with the sensor bias bounded by 0.4 the design survives: the expectations, written
    # for the spec as written, are not judged and the exit code is the design's
    code, out, _ = run_cli("check", str(spec), "--set", "u2.bound=0.4")
    assert code == 0 and "expect: verdicts were written for the spec as written" in out
    row = _run_row(db_path, _run_id(out))
    assert row["design_verdict"] == "no_counterexample" and row["expectations_met"] is None
    # --expect judges them on the variant: the expected counterexample is missing
    code, out, _ = run_cli("check", str(spec), "--set", "u2.bound=0.4", "--expect")
    assert code == 1
    assert _run_row(db_path, _run_id(out))["expectations_met"] == 0
    with sqlite3.connect(db_path) as conn:
        bound = conn.execute("select json_extract(overrides, '$.\"u2.bound\"') from runs "
                             "where id = ?", [row["id"]]).fetchone()[0]
    assert bound == 0.4


def test_set_reaches_the_sampling_rate_method_and_reference(
        run_cli: Callable[..., CliResult], db_path: Path, tmp_path: Path) -> None:
    spec = tmp_path / "sampled.yaml"
    spec.write_text("nlverify: 1\nname: sampled\nplant: {class: L, P: {tf: {num: [1.0], "
                    "den: [1.0, 1.0]}}, F: ['0']}\ncontroller: {gain: 2.0}\n"
                    "reference: {step: 1.0}\nchecks: [structure]\n")
    code, out, _ = run_cli("check", str(spec), "--json", "--set", "rate_hz=50",
                           "--set", "method=zoh", "--set", "r=0.25")
    assert code == 0, out
    data = json.loads(out)
    assert data["overrides"] == {"rate_hz": 50.0, "method": "zoh", "r": 0.25}
    from nlverify.units import built_system

    _, system = built_system(spec.read_text(), str(spec),
                             (("rate_hz", 50.0), ("method", "zoh"), ("r", 0.25)))
    assert system.sampling is not None
    assert (system.sampling.rate_hz, system.sampling.method) == (50.0, "zoh")
    assert float(system.reference) == 0.25


@pytest.mark.parametrize(("item", "message"), [
    ("u2.bound=-1", "--set u2.bound=-1: disturbances.u2.bound: expected a number at least 0"),
    ("nosuch=1", "--set nosuch: not a parameter of the spec"),
    ("rate_hz=0", "--set rate_hz=0: controller.sampling.rate_hz:"),
    ("=3", "--set =3: expected NAME=VALUE"),
])
def test_a_bad_override_is_one_line_exit_2_nothing_written(
        run_cli: Callable[..., CliResult], db_path: Path, item: str, message: str) -> None:
    code, out, err = run_cli("check", str(SPECS / "example11.yaml"), "--set", item)
    assert code == 2 and message in " ".join(err.split()), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not db_path.exists()


def test_every_planned_check_is_vetted_before_the_first_runs(
        run_cli: Callable[..., CliResult], db_path: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    from nlverify.checks.structure import StructureCheck

    ran: list[str] = []
    monkeypatch.setattr(StructureCheck, "run", lambda *a: ran.append("structure") or [])
    spec = tmp_path / "bad-map.yaml"
    spec.write_text(example11_spec("bad-map", checks="{structure: null, incremental: "
                                                     "{maps: [G]}}"))
    code, _, err = run_cli("check", str(spec))
    assert code == 2 and "no map named 'G'" in err
    assert ran == []  # refused before structure (planned first) ran


def test_a_check_that_does_not_apply_is_skipped_with_its_reason(
        run_cli: Callable[..., CliResult], tmp_path: Path) -> None:
    spec = tmp_path / "linear.yaml"
    spec.write_text("nlverify: 1\nname: linear\nplant: {states: {x: 0}, outputs: {y: x}, "
                    "dynamics: {x: '-x + u'}}\ncontroller: {gain: 2.0}\n"
                    "checks: [structure, incremental]\n")
    code, out, _ = run_cli("check", str(spec), "--json")
    data = json.loads(out)
    assert data["skipped"] == [{"check": "incremental", "reason":
                                "this design has no algebraic map and no controller states"}]


# ---------------------------------------------------------------------------------------
# The store: typed reading, prefixes, and the migration of a schema-1 database.


def test_a_schema_1_database_is_brought_forward_with_typed_evidence(tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    shutil.copy(V1_DATABASE, db)
    with sqlite3.connect(db) as conn:
        before = conn.execute("select count(*) from check_results").fetchone()[0]
    store = Store.open(db)
    try:
        assert store.schema_version == 4
        runs = store.runs()
        assert len(runs) == 5
        ex11 = next(r for r in runs if r.command == "nlverify check specs/example11.yaml")
        assert ex11.expectations_met is True and ex11.design_verdict == "falsified"
        assert ex11.spec_path == "specs/example11.yaml" and ex11.overrides == {}
        kinds = []
        for run in runs:
            for result in store.results(run.id):
                kinds.append(result.evidence.kind)
                assert result.evidence.kind != "note", (run.spec_name, result.target)
        assert len(kinds) == before
        assert {"loop", "poles", "growth", "theory", "search", "sweep", "bisection",
                "unimodular", "inverse"} <= set(kinds)
        cases = store.stored_cases(ex11.id, "montecarlo")
        assert cases and all(c.case.stage for c in cases)
    finally:
        store.close()


def test_replay_reproduces_a_run_stored_by_schema_1(
        run_cli: Callable[..., CliResult], tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    shutil.copy(V1_DATABASE, db)
    with sqlite3.connect(db) as conn:
        run_id = conn.execute("select id from runs where spec_name = 'example11' "
                              "and command = 'nlverify check specs/example11.yaml'"
                              ).fetchone()[0]
    code, out, err = run_cli("replay", run_id[:6], "--case", "0", "--db", str(db))
    assert code == 0, err
    assert "every stored metric reproduced exactly" in out


def test_reading_a_schema_1_database_read_only_changes_no_byte(tmp_path: Path) -> None:
    db = tmp_path / "archived.db"
    shutil.copy(V1_DATABASE, db)
    data = db.read_bytes()
    store = Store.open(db, readonly=True)
    try:
        assert store.schema_version == 4 and len(store.runs()) == 5
    finally:
        store.close()
    assert db.read_bytes() == data
    assert not Path(f"{db}-wal").exists()


def test_run_ids_are_taken_by_unique_prefix(tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    shutil.copy(V1_DATABASE, db)
    store = Store.open(db)
    try:
        ids = [r.id for r in store.runs()]
        run = store.run(ids[0][:8])
        assert run is not None and run.id == ids[0]
        assert store.run("zzzz") is None
        shared = next((a[:1] for a in ids if sum(b[:1] == a[:1] for b in ids) > 1), None)
        if shared is not None:
            with pytest.raises(UsageError, match="ambiguous"):
                store.run(shared)
    finally:
        store.close()


def test_runs_are_filtered_by_spec_verdict_and_date(tmp_path: Path) -> None:
    db = tmp_path / "old.db"
    shutil.copy(V1_DATABASE, db)
    store = Store.open(db)
    try:
        assert {r.spec_name for r in store.runs(spec="example11")} == {"example11"}
        assert all(r.design_verdict == "falsified" for r in store.runs(verdict="falsified"))
        assert store.runs(since="2999-01-01") == []
        newest = store.runs(limit=2)
        assert [r.id for r in newest] == [r.id for r in store.runs()[-2:]]
    finally:
        store.close()


# ---------------------------------------------------------------------------------------
# Work units: picklable, and the same results in any process.


def _units(tmp_path: Path) -> list[WorkUnit]:
    spec = tmp_path / "units.yaml"
    spec.write_text(example11_spec(
        "units", checks="{structure: null, incremental: {samples: 200, refine: 1, "
                        "radii: [1, 10, 100]}, montecarlo: {samples: 12, "
                        "optimizer_iterations: 2}}"))
    return units_of(prepare(str(spec)))


def test_units_give_bit_identical_results_in_a_process_pool(tmp_path: Path) -> None:
    units = _units(tmp_path)
    assert [u.check for u in units] == ["structure", "incremental", "montecarlo"]
    assert len({u.key for u in units}) == 3
    serial = [[r.to_json() for r in run_unit(u)] for u in units]
    with ProcessPoolExecutor(max_workers=2) as pool:
        pooled = [[r.to_json() for r in results]
                  for results in pool.map(run_unit, list(reversed(units)))]
    assert list(reversed(pooled)) == serial


def test_a_unit_and_a_used_system_pickle(tmp_path: Path) -> None:
    units = _units(tmp_path)
    assert pickle.loads(pickle.dumps(units[2])) == units[2]
    assert pickle.loads(pickle.dumps(units[2])).key == units[2].key
    import numpy as np

    from nlverify.sim.disturbances import draw
    from nlverify.sim.engine import SimulationSettings, simulate_batch
    from nlverify.units import built_system

    _, system = built_system(units[0].spec_text, units[0].spec_file)
    batch = draw("constant", 3, system.loop.w_bound, seed=1)
    settings = SimulationSettings(horizon=2.0)
    first = simulate_batch(system, batch, settings, engine="numpy")  # compiles, caches
    system.loop.f(0.0, np.array([0.5]), np.array([0.1, 0.2]))
    again = pickle.loads(pickle.dumps(system))
    second = simulate_batch(again, batch, settings, engine="numpy")
    np.testing.assert_array_equal(second.sup_state, first.sup_state)


def test_chunks_of_a_search_try_exactly_the_random_cases_of_the_whole(tmp_path: Path) -> None:
    import dataclasses

    unit = _units(tmp_path)[2]
    whole = run_unit(unit)[0]
    first = run_unit(dataclasses.replace(unit, index_range=(0, 5)))[0]
    second = run_unit(dataclasses.replace(unit, index_range=(5, 12)))[0]
    from nlverify.evidence import SearchEvidence

    assert isinstance(whole.evidence, SearchEvidence)
    assert isinstance(first.evidence, SearchEvidence)
    assert isinstance(second.evidence, SearchEvidence)
    assert first.evidence.tried["random"] + second.evidence.tried["random"] == \
        whole.evidence.tried["random"] == 12
    assert "optimizer" in first.evidence.tried and "optimizer" not in second.evidence.tried
    assert first.evidence.failures["random"] + second.evidence.failures["random"] == \
        whole.evidence.failures["random"]


# ---------------------------------------------------------------------------------------
# One direction of imports between the package's parts.

LAYERS: list[set[str]] = [
    {"__init__", "errors", "evidence", "verdicts", "progress", "memo"},  # the vocabulary
    {"expr"},
    {"spec"},
    {"model", "store"},  # the store knows results, not checks
    {"sim"},
    # the mathematics of the checks and of `nlverify design`
    {"analysis", "certify", "youla", "design"},
    {"falsify"},  # the counterexample search, which uses the linear analysis and pieces
    {"checks"},
    {"units", "catalog"},
    {"pipeline", "campaign"},
    {"report"},  # HTML pages and plots of stored runs
    {"app"},  # one module per command
    {"api"},  # the Python API: the commands' app functions, typed (docs/python-api.md)
    {"render"},  # with cli, the only ones that know rich
    {"cli"},  # parses and renders
]


def _layer(part: str) -> int:
    for i, layer in enumerate(LAYERS):
        if part in layer:
            return i
    raise AssertionError(f"nlverify/{part}: give it a layer in tests/test_foundation.py")


def _imports(path: Path) -> set[str]:
    parts = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and \
                node.module.split(".")[0] == "nlverify":
            module = node.module.split(".")
            parts.update([module[1]] if len(module) > 1 else
                         ["__init__" if a.name == "__version__" else a.name
                          for a in node.names])
        elif isinstance(node, ast.Import):
            parts.update(a.name.split(".")[1] for a in node.names
                         if a.name.startswith("nlverify."))
    return parts


def test_imports_point_one_way_between_the_parts_of_the_package() -> None:
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        part = path.relative_to(PACKAGE).with_suffix("").parts[0]
        # the package's front door re-exports the API (imported on first use)
        front = {"api"} if path == PACKAGE / "__init__.py" else set()
        for imported in _imports(path) - {part} - front:
            if _layer(imported) > _layer(part) or (
                    _layer(imported) == _layer(part) and _layer(part) != 0):
                wrong.append(f"{path.relative_to(ROOT)} imports nlverify.{imported}")
    assert wrong == []


def test_only_the_cli_and_render_know_click_and_rich() -> None:
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path.relative_to(PACKAGE).with_suffix("").parts[0] in ("cli", "render"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            wrong += [f"{path.relative_to(ROOT)} imports {name}" for name in names
                      if name.split(".")[0] in ("click", "rich")]
    assert wrong == []


# The options and the docstrings (--help, examples included) are most of the CLI; what
# each command does beyond them is a parse and a call (the tables are in render/).
CLI_LINES = 450


def test_cli_commands_are_a_parse_and_a_call() -> None:
    long = []
    for path in sorted((PACKAGE / "cli").glob("*.py")):
        source = path.read_text()
        assert len(source.splitlines()) < CLI_LINES, path.name
        for node in ast.parse(source).body:
            if isinstance(node, ast.FunctionDef) and node.decorator_list:
                body = [s for s in node.body[1:] if not isinstance(s, ast.ImportFrom)]
                if len(body) > 4:
                    long.append(f"{path.name}:{node.name}")
    assert long == []
