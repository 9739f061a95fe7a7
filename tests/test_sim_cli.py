"""`nlverify simulate` and `nlverify bench` through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nlverify.app.bench import theta_hats
from tests.conftest import ROOT, Cli

EX11 = str(ROOT / "specs" / "example11.yaml")
APPC = str(ROOT / "specs" / "appendixC-discrete-model-follower.yaml")


def test_simulate_prints_metrics_and_writes_the_plot(run_cli: Cli, tmp_path: Path) -> None:
    plot = tmp_path / "ex11.svg"
    code, out, err = run_cli("simulate", EX11, "--disturbance", "constant", "-n", "3",
                             "--horizon", "5", "--plot", str(plot))
    assert code == 0, err
    assert "example11: constant disturbance, fast engine" in out and "sup |y|" in out
    text = plot.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text


def test_simulate_json_reproduces_the_closed_form_of_example_11(run_cli: Cli) -> None:
    code, out, _ = run_cli("simulate", EX11, "--disturbance", "vertex", "-n", "4",
                           "--horizon", "2", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["engine"] == "fast" and len(data["trajectories"]) == 4
    for row in data["trajectories"]:
        d1, d2 = row["disturbance"]["params"]["offset"]
        # u = u1 - C(u2 + y) with C = 1 + (.)^2: y' = -2 d2 y - d2^2 - d2 - y + d1, y(0) = 0.
        a, b = -(2 * d2 + 1), d1 - d2 ** 2 - d2
        y_T = b / a * (np.exp(2 * a) - 1)
        assert row["final_error"] == pytest.approx(-y_T, rel=1e-8)
        assert row["diverged"] is False
    assert data["step_halving_error"] < 1e-9


def test_simulate_with_the_reference_engine_and_a_parameter(run_cli: Cli) -> None:
    code, out, err = run_cli("simulate", APPC, "--engine", "reference", "--horizon", "0.5",
                             "--set", "theta_hat=1", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["parameters"]["theta_hat"] == 1.0 and data["sampling"]["rate_hz"] == 400
    assert data["trajectories"][0]["diverged"] is False


@pytest.mark.parametrize(("args", "message"), [
    (("--disturbance", "brownian"), "unknown disturbance family"),
    (("--disturbance", "sinusoid:fmax"), "expected FAMILY"),
    (("--disturbance", "piecewise:color=1"), "no option 'color'"),
    (("--set", "nope=1"), "not a parameter of the spec"),
    (("--plot", "out.png"), "SVG"),
    (("--plot", "no/such/folder/out.svg"), "does not exist or is not writable"),
    (("--set", "=3"), "expected NAME=VALUE"),
])
def test_simulate_bad_arguments_exit_2(run_cli: Cli, args: tuple[str, ...], message: str,
                                       tmp_path: Path) -> None:
    code, out, err = run_cli("simulate", EX11, *args)
    assert code == 2 and message in err and not list(tmp_path.glob("*.png"))


def test_simulate_zoh_on_a_nonlinear_controller_is_a_spec_problem(run_cli: Cli,
                                                                   tmp_path: Path) -> None:
    spec = tmp_path / "zoh.yaml"
    spec.write_text(Path(APPC).read_text().replace("method: rk4", "method: zoh"))
    code, _, err = run_cli("simulate", str(spec), "--horizon", "0.1")
    assert code == 2 and "not LTI" in err


def test_bench_reports_four_implementations_their_ratios_and_agreement(run_cli: Cli
                                                                       ) -> None:
    code, out, err = run_cli("bench", "--n", "8", "--reference-n", "1", "--plain-n", "1",
                             "--rounds", "1", "--horizons", "--json")
    assert code == 0, err
    data = json.loads(out)
    rows = data["rows"]
    assert set(rows) == {"fast", "scalar", "handwritten", "plain_solve_ivp", "reference"}
    assert rows["fast"]["n"] == 8 and rows["reference"]["n"] == 1
    fast = rows["fast"]["trajectories_per_second"]
    for key in ("plain_solve_ivp", "handwritten", "reference", "scalar"):
        ratio = data[f"ratio_to_{key}"]
        assert ratio == pytest.approx(fast / rows[key]["trajectories_per_second"])
    agreement = data["agreement"]
    # 8 trajectories: one block of lanes per thread, the same doubles as without lanes
    assert agreement["scalar_bit_identical"] == 1.0
    # The hand-written kernel integrates the same grid: round-off only.
    assert agreement["handwritten_max_final_state_difference"] < 1e-10
    assert agreement["handwritten_max_sup_y_difference"] < 1e-12
    # RK4 (h = 1/4000) against RK45 / DOP853 at rtol 1e-6 on the same sampled algorithm.
    assert agreement["plain_max_final_state_difference"] < 1e-4
    assert agreement["reference_max_final_state_difference"] < 1e-4
    assert agreement["reference_diverged_flags_equal"] == 1.0
    assert [r["horizon"] for r in data["horizons"]] == [10.0, 20.0, 40.0]
    assert all(0 < r["peak_traced_mib"] < 1024 for r in data["horizons"])
    code, out, _ = run_cli("bench", "--n", "2", "--reference-n", "0", "--plain-n", "0",
                           "--rounds", "1")
    assert code == 0 and "trajectories/s" in out and "hand-written" in out
    # a baseline that was not measured has no ratio: "–", never "nanx"
    assert "nan" not in out.lower() and "fast engine: – plain solve_ivp" in out
    code, out, _ = run_cli("bench", "--n", "2", "--reference-n", "0", "--plain-n", "0",
                           "--rounds", "1", "--json")

    def strict(constant: str) -> None:
        raise ValueError(f"not JSON: {constant}")

    data = json.loads(out, parse_constant=strict)  # NaN is not JSON
    assert code == 0 and data["ratio_to_plain_solve_ivp"] is None
    assert data["ratio_to_reference"] is None and data["ratio_to_handwritten"] > 0


def test_theta_hat_draws_are_uniform_on_1_3_and_prefix_stable() -> None:
    values = theta_hats(2000, seed=0)
    assert values.min() >= 1 and values.max() <= 3
    assert abs(values.mean() - 2) < 0.05
    np.testing.assert_array_equal(theta_hats(5, seed=0), values[:5])
