"""The fixed cost of a small command: what it imports.

Each command runs in a fresh interpreter (an import made by an earlier test would hide
one here), then the modules it imported are listed. A module named below takes a
second or more to import and the command does not use it: an import of it at the top of
a module on the command's path makes the test fail.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import example11_spec, in_a_fresh_process

ROOT = Path(__file__).resolve().parent.parent
# scipy.signal alone is 1.5 s (it imports scipy.stats, interpolate and optimize); numba
# and cvxpy a second each; matplotlib is for plots only.
# scipy.optimize (a second: scipy parses its docstrings): the lyapunov check's centre is
# x(0) when the loop is at rest there, without the root finder (certify/loop.py _at_rest).
UNUSED_BY_VALIDATE = ("scipy.signal", "scipy.stats", "scipy.optimize", "numba", "llvmlite",
                      "cvxpy", "matplotlib", "sqlite_utils", "control")
UNUSED_BY_RESULTS = ("sympy", "scipy", "numba", "cvxpy", "matplotlib", "control",
                     "nlverify.spec.models", "yaml")  # the spec's models: pydantic schemas


def imported_by(*args: str, cache: Path | None = None) -> set[str]:
    """The modules imported by ``nlverify ARGS`` in a fresh interpreter (with ``cache`` as
    its cache directory: validate answers a spec it validated before from a memo there,
    without building it)."""
    env = None if cache is None else {"NLVERIFY_CACHE_DIR": str(cache)}
    return in_a_fresh_process(*args, env=env)[2]


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Example 11 with every check: its plant is a transfer function (realized when the
    model is built) and validate asks each check whether it applies."""
    path = tmp_path_factory.mktemp("lazy") / "example11.yaml"
    path.write_text(example11_spec(
        "lazy", checks="[structure, incremental, lyapunov, montecarlo]"))
    return path


@pytest.fixture(scope="module")
def validate_modules(spec_file: Path, tmp_path_factory: pytest.TempPathFactory) -> set[str]:
    # an empty cache: the spec is validated in full (each xdist worker runs this fixture)
    return imported_by("validate", str(spec_file), cache=tmp_path_factory.mktemp("cache"))


def test_validate_imports_no_simulation_solver_or_plotting(validate_modules: set[str]
                                                           ) -> None:
    modules = validate_modules
    assert "sympy" in modules  # the model was built (else the test proves nothing)
    assert {m for m in UNUSED_BY_VALIDATE if m in modules} == set()


def test_results_list_imports_no_numerical_stack(tmp_path: Path) -> None:
    from nlverify.store.db import Store

    db = tmp_path / "runs.db"
    Store.open(str(db)).close()  # an empty store, with its schema
    modules = imported_by("results", "list", "--db", str(db))
    assert "nlverify.render.store" in modules  # the listing was rendered
    assert {m for m in UNUSED_BY_RESULTS if m in modules} == set()


def test_validate_imports_only_the_checks_it_plans(validate_modules: set[str]) -> None:
    # the spec plans structure, incremental, lyapunov and montecarlo, not these
    modules = validate_modules
    unplanned = ("nlverify.checks.lambda_program", "nlverify.checks.requirements",
                 "nlverify.checks.harmonics")
    assert "nlverify.checks.montecarlo" in modules
    assert {m for m in unplanned if m in modules} == set()


def test_validate_imports_the_montecarlo_options_not_its_search(validate_modules: set[str]
                                                               ) -> None:
    # a planned montecarlo check is asked for its options and accepts(); its search, the
    # engine and the classification are imported when it runs
    modules = validate_modules
    assert {"nlverify.checks.montecarlo", "nlverify.falsify.options"} <= modules
    running = ("nlverify.sim.engine", "nlverify.falsify.search", "nlverify.falsify.classify",
               "nlverify.falsify.simulate", "nlverify.falsify.adaptive")
    assert {m for m in running if m in modules} == set()


def test_every_listed_check_module_registers_its_name() -> None:
    from nlverify.checks.registry import CHECK_MODULES, check_names, load_all

    assert list(load_all()) == check_names() == list(CHECK_MODULES)
