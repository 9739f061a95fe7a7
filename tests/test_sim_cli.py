"""`nlverify simulate` and `nlverify bench` through the CLI."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from nlverify.bench import theta_hats

ROOT = Path(__file__).resolve().parent.parent
EX11 = str(ROOT / "specs" / "example11.yaml")
APPC = str(ROOT / "specs" / "appendixC-discrete-model-follower.yaml")
Cli = Callable[..., tuple[int, str, str]]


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


def test_bench_reports_throughput_agreement_and_memory(run_cli: Cli) -> None:
    code, out, err = run_cli("bench", "--n", "8", "--reference-n", "1", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["n"] == 8 and data["reference_n"] == 1
    assert data["ratio"] == pytest.approx(data["fast_trajectories_per_second"]
                                          / data["reference_trajectories_per_second"])
    # Same sampled algorithm; the plant integrated by RK4 (h = 1/4000) vs DOP853 at rtol 1e-6.
    assert data["agreement"]["max_final_error_difference"] < 1e-5
    assert data["agreement"]["diverged_flags_equal"] == 1.0
    assert 0 < data["peak_traced_mib"] < 1024
    code, out, _ = run_cli("bench", "--n", "2", "--reference-n", "0")
    assert code == 0 and "trajectories/s" in out


def test_theta_hat_draws_are_uniform_on_1_3_and_prefix_stable() -> None:
    values = theta_hats(2000, seed=0)
    assert values.min() >= 1 and values.max() <= 3
    assert abs(values.mean() - 2) < 0.05
    np.testing.assert_array_equal(theta_hats(5, seed=0), values[:5])
