"""The spec's optional ``units:`` (states, outputs, time) on the plots' axes: `simulate
--plot` and the report's envelope; names that are no signal and units that are no plain
text refused as one located line, exit 2."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.conftest import Cli

# x' = -x + u, u = -y, y = x: a first-order loop with one state, in metres and seconds.
SPEC = """nlverify: 1
name: units
plant: {states: {x: 0.5}, inputs: [u], outputs: {y: x}, dynamics: {x: "-x + u"}}
controller: {map: "-y"}
disturbances: {u1: {bound: 0.1}}
checks: {montecarlo: {samples: 8, horizon: 1, optimizer_iterations: 1}}
units: UNITS
"""


def _spec(tmp_path: Path, units: str) -> Path:
    path = tmp_path / "units.yaml"
    path.write_text(SPEC.replace("UNITS", units))
    return path


def _texts(svg: str) -> set[str]:
    """The texts of a matplotlib SVG (drawn as paths, each kept beside as a comment)."""
    return set(re.findall(r"<!-- (.*?) -->", svg))


def test_simulate_plot_writes_the_declared_units_on_its_axes(run_cli: Cli, tmp_path: Path
                                                              ) -> None:
    plot = tmp_path / "units.svg"
    code, _, err = run_cli("simulate", str(_spec(tmp_path, "{time: s, x: m, y: m}")),
                           "-n", "2", "--horizon", "1", "--plot", str(plot))
    assert code == 0, err
    texts = _texts(plot.read_text())
    assert {"y [m]", "x [m]", "t [s]"} <= texts, sorted(texts)
    assert "u" in texts and not any(t.startswith("u [") for t in texts)  # none declared


def test_the_report_envelope_writes_the_units(run_cli: Cli, tmp_path: Path) -> None:
    spec = _spec(tmp_path, "{time: s, y: m}")
    code, out, err = run_cli("check", str(spec), "--json")
    assert code in (0, 1, 3), err
    page = tmp_path / "run.html"
    code, _, err = run_cli("report", json.loads(out)["run_id"], "-o", str(page))
    assert code == 0, err
    texts = _texts(page.read_text())
    assert {"y [m]", "t [s]"} <= texts, sorted(texts)


@pytest.mark.parametrize(("units", "where", "message"), [
    ("{time: s, z: kg}", ":7:1: units: 'z' names no state, output or 'time' (known: time, "
     "x, y)", None),
    ('{x: "[m]"}', ":7:", "units.x: unit '[m]': give it as plain text"),
    ('{x: "$m$"}', ":7:", "units.x: unit '$m$'"),
])
def test_units_that_name_no_signal_or_are_not_plain_text_are_refused(
        run_cli: Cli, tmp_path: Path, units: str, where: str, message: str | None) -> None:
    code, out, err = run_cli("validate", str(_spec(tmp_path, units)))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and where in err, err
    assert message is None or message in err, err


def test_an_l_plant_takes_units_for_its_outputs(run_cli: Cli, tmp_path: Path) -> None:
    from tests.conftest import example11_spec

    path = tmp_path / "l.yaml"
    path.write_text(example11_spec("l-units", header="units: {time: s, y: rad}\n"))
    assert run_cli("validate", str(path))[0] == 0
    path.write_text(example11_spec("l-units", header="units: {x: rad}\n"))
    code, _, err = run_cli("validate", str(path))
    assert code == 2 and "'x' names no state, output or 'time' (known: time, y)" in err
