"""`nlverify validate` of a spec it found valid before, under the same code, answers from a
memo without building the model; anything else is validated in full, every time."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from nlverify.app import validated
from tests.conftest import example11_spec, in_a_fresh_process

ROOT = Path(__file__).resolve().parent.parent
SPEC = example11_spec("twice", checks="[structure, incremental, montecarlo]")
# An edit the loader accepts and the model build refuses: F names no input of P.
UNBUILDABLE = SPEC.replace('F: ["y**2"]', 'F: ["z**2"]')


@pytest.fixture
def memo_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("NLVERIFY_CACHE_DIR", str(folder))
    return folder


def _validate_in_a_new_process(spec: Path) -> tuple[int, str, bool]:
    """validate's exit code and output, and whether it imported sympy (built a model)."""
    code, out, modules = in_a_fresh_process("validate", str(spec),
                                            env={"COLUMNS": "500"})  # the path on one line
    return code, out, "sympy" in modules


def test_a_spec_valid_before_is_answered_without_building_its_model(
        memo_dir: Path, tmp_path: Path) -> None:
    spec = tmp_path / "memo.yaml"
    spec.write_text(SPEC)
    first = _validate_in_a_new_process(spec)
    again = _validate_in_a_new_process(spec)
    assert first == (0, f"ok {spec} (twice)", True)  # built, found valid, remembered
    assert again == (0, f"ok {spec} (twice)", False)  # the same answer, no model built
    # an edit the model build refuses is judged in full: its error, exit 2
    spec.write_text(UNBUILDABLE)
    code, out, built = _validate_in_a_new_process(spec)
    assert (code, out, built) == (2, "", True)


def test_a_spec_found_invalid_is_never_remembered(run_cli, memo_dir: Path, tmp_path: Path
                                                  ) -> None:
    spec = tmp_path / "bad.yaml"
    spec.write_text(UNBUILDABLE)
    for _ in range(2):
        code, out, err = run_cli("validate", str(spec))
        assert code == 2 and out == ""
        assert err == f"error: {spec}:8:7: plant.F[0]: in 'z**2': undefined symbol 'z' " \
                      "(known here: y)\n"
    assert not any(p.is_file() for p in memo_dir.rglob("*"))


def test_new_code_validates_again_and_drops_the_old_memo(
        run_cli, memo_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from nlverify import pipeline

    built: list[str] = []
    prepare_loaded = pipeline.prepare_loaded

    def counted(loaded, *args, **kwargs):  # type: ignore[no-untyped-def]
        built.append(loaded.spec.name)
        return prepare_loaded(loaded, *args, **kwargs)

    monkeypatch.setattr(pipeline, "prepare_loaded", counted)
    spec = tmp_path / "memo.yaml"
    spec.write_text(SPEC)
    for code_name in ("old", "old", "new", "new"):
        monkeypatch.setattr(validated, "_code_name", lambda name=code_name: name)
        code, out, err = run_cli("validate", str(spec))
        assert code == 0 and out == f"ok {spec} (twice)\n", err
    assert built == ["twice", "twice"]  # once under each code
    assert sorted(p.name for p in (memo_dir / "validated").iterdir()) == ["new"]
    # the code's name follows nlverify's modules: one touched is other code
    monkeypatch.undo()
    name = validated._code_name()
    module = Path(validated.__file__)
    stat = module.stat()
    try:
        os.utime(module, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
        assert validated._code_name() != name
    finally:
        os.utime(module, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert validated._code_name() == name


def test_a_cache_that_cannot_be_written_only_costs_time(
        run_cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocked = tmp_path / "a-file"
    blocked.write_text("not a directory")
    monkeypatch.setenv("NLVERIFY_CACHE_DIR", str(blocked))
    spec = tmp_path / "memo.yaml"
    spec.write_text(SPEC)
    for _ in range(2):
        code, out, err = run_cli("validate", str(spec))
        assert code == 0 and out == f"ok {spec} (twice)\n", err
    assert blocked.read_text() == "not a directory"
