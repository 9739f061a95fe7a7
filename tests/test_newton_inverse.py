"""M without a closed-form inverse: the residual-checked Newton solve stands in for M⁻¹."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import scipy.optimize

from nlverify.model.build import build_system
from nlverify.spec.load import load_spec_file

SPEC = """\
nlverify: 1
name: newton-M
plant:
  class: L
  output: [y]
  M: {map: ["y + tanh(y)"]}
  P: {tf: {num: [1], den: [1, 0]}}
  F: ["0"]
controller:
  undo: {C_P: {gain: 2}}
disturbances:
  u1: {bound: 0.5}
  u2: {bound: 0.5}
checks: [structure]
"""


def _write(tmp_path: Path) -> Path:
    path = tmp_path / "newton.yaml"
    path.write_text(SPEC)
    return path


def _M(y: float) -> float:
    return y + np.tanh(y)


def test_structure_check_accepts_the_numerical_inverse(run_cli, tmp_path: Path) -> None:
    code, out, _ = run_cli("check", str(_write(tmp_path)), "--json")
    assert code == 0
    verdicts = {c["target"]: c for c in json.loads(out)["checks"]}
    assert verdicts["M"]["verdict"] == "proved"
    assert verdicts["M"]["metrics"]["max_relative_residual"] < 1e-9


def test_closed_loop_matches_an_independent_root_finder(tmp_path: Path) -> None:
    # P = 1/s, zeta = x: y = M^-1(x); undo with C_P = 2, F = 0, r = 0 gives
    # x' = -2 M(M^-1(x) + u2) + u1.
    system = build_system(load_spec_file(_write(tmp_path)))
    rng = np.random.default_rng(7)
    for x, u1, u2 in rng.uniform([-50, -0.5, -0.5], [50, 0.5, 0.5], size=(50, 3)):
        y = scipy.optimize.brentq(lambda v, x=x: _M(v) - x, -100, 100, xtol=1e-14)
        expected = -2 * _M(y + u2) + u1
        got = system.loop.f(0.0, np.array([x]), np.array([u1, u2]))[0]
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)


def test_a_map_that_is_not_onto_gives_nan_not_a_wrong_number(tmp_path: Path) -> None:
    path = tmp_path / "square.yaml"
    path.write_text(SPEC.replace('"y + tanh(y)"', '"y**2 + exp(y)"'))
    system = build_system(load_spec_file(path))
    # y**2 + exp(y) > 0.7 for every real y, so z = -1 has no preimage.
    out = system.loop.signal("y", 0.0, np.array([[-1.0], [4.0]]), np.zeros((2, 2)))
    assert np.isnan(out[0, 0])
    assert abs(out[1, 0] ** 2 + np.exp(out[1, 0]) - 4.0) < 1e-9
