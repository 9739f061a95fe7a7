"""`nlverify lambda` and the `lambda` check through the CLI, on the catalog and on specs
written here; the re-simulated errors are checked against scipy.signal.lsim of the LTI
loop (the true plants here are LTI)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from tests.conftest import SPECS, Cli

LAG_PLANT = ("plant:\n  states: {x1: 0, x2: 0}\n  inputs: [u]\n  outputs: {y: x1}\n"
             "  dynamics: {x1: \"x2\", x2: \"5*(u - x1 - 1.2*x2)\"}\n")
NOMINAL_PLANT = ("plant:\n  states: {x1: 0}\n  inputs: [u]\n  outputs: {y: x1}\n"
                 "  dynamics: {x1: \"-x1 + u\"}\n")


def lambda_spec(name: str, plant: str = LAG_PLANT, gamma: str = "0.5",
                data: str = "    simulate: {horizon: 10, dt: 0.01}\n", c0: str = "",
                basis: str = "    - {gain: 1}\n    - {tf: {num: [2], den: [1, 2]}}\n") -> str:
    """A λ-program spec: line 11 is ``P0:``, 12 ``gamma:``, then ``C0:`` when given (13),
    ``basis:`` (13, its elements from 14) and ``data:`` after them."""
    return (f"nlverify: 1\nname: {name}\n{plant}controller: {{gain: 1}}\n"
            "reference: {step: 1.0}\nlambda_program:\n"
            f"  P0: {{tf: {{num: [1], den: [1, 1]}}}}\n  gamma: {gamma}\n{c0}"
            f"  basis:\n{basis}  data:\n{data}checks: [lambda]\n")


def run_json(run_cli: Cli, path: Path | str, *args: str) -> tuple[int, dict[str, object]]:
    code, out, err = run_cli("lambda", str(path), "--json", *args)
    assert code in (0, 1, 3), err
    return code, json.loads(out)


def lsim_error(plant_num: list[float], plant_den: list[float], controller: dict[str, list[float]],
               horizon: float = 10.0, dt: float = 0.01) -> float:
    """‖r − y‖₂ of the LTI loop's unit-step response, trapezoidal on the same grid."""
    t = np.arange(0, horizon + dt / 2, dt)
    n = np.polymul(plant_num, controller["num"])
    char = np.polyadd(np.polymul(plant_den, controller["den"]), n)
    y = scipy.signal.lsim((n, char), np.ones_like(t), t)[1]
    return float(np.sqrt(np.trapezoid((1 - y) ** 2, t)))


@pytest.mark.slow
def test_catalog_lambda_reduces_tracking_error(run_cli: Cli, db_path: Path) -> None:
    code, data = run_json(run_cli, SPECS / "sec241-lambda.yaml")
    assert code == 0
    checks = {c["target"]: c for c in data["checks"]}  # type: ignore[attr-defined]
    assert checks["program"]["verdict"] == "proved"
    assert checks["tracking"]["verdict"] == "proved"
    assert data["run_id"] is not None and db_path.exists()
    ev = data["lambda_program"]
    assert isinstance(ev, dict)
    assert ev["kind"] == "lambda_program" and ev["small_gain"] <= 1
    objectives = [i["objective"] for i in ev["iterations"] if i["accepted"]]
    assert all(b <= a for a, b in zip(objectives, objectives[1:], strict=False))
    assert all(c["satisfied"] for c in ev["checkpoints"])
    # the data's C0 error: the program's prediction at λ = 0 is the measured one
    np.testing.assert_allclose(ev["predicted_error_c0"], ev["measured_error_c0"], rtol=1e-5)
    # the measured errors, against lsim of the true LTI loop 1/((s+1)(0.2s+1))
    np.testing.assert_allclose(ev["measured_error"], lsim_error([1], [0.2, 1.2, 1],
                                                                ev["controller"]), rtol=1e-5)
    np.testing.assert_allclose(ev["measured_error_c0"],
                               lsim_error([1], [0.2, 1.2, 1], {"num": [1], "den": [1]}),
                               rtol=1e-5)
    assert ev["measured_error"] < 0.5 * ev["measured_error_c0"]


def test_catalog_inconsistent_data_fail_at_a_checkpoint(run_cli: Cli) -> None:
    code, data = run_json(run_cli, SPECS / "sec241-lambda-inconsistent.yaml")
    assert code == 0  # the spec expects falsified
    (program,) = data["checks"]  # type: ignore[misc]
    assert program["verdict"] == "falsified"
    assert "at t = 2.5" in program["summary"]
    ev = data["lambda_program"]
    assert isinstance(ev, dict) and ev["failing_checkpoint"] == 2.5
    first = ev["checkpoints"][0]
    assert first["reachable"] < first["eta1_norm"]


def test_nominal_plant_prediction_is_exact(run_cli: Cli, tmp_path: Path) -> None:
    """True plant = P0 (Q_p = 0): the tracking error under C(λ*) is what the program
    predicted, up to the filters' discretization."""
    path = tmp_path / "nominal.yaml"
    path.write_text(lambda_spec("nominal", NOMINAL_PLANT), encoding="utf-8")
    code, data = run_json(run_cli, path, "--no-store")
    assert code == 0
    ev = data["lambda_program"]
    assert isinstance(ev, dict)
    np.testing.assert_allclose(ev["measured_error"], ev["predicted_error"], rtol=1e-4)
    assert ev["measured_error"] < ev["measured_error_c0"]


def test_large_gamma_returns_lambda_zero(run_cli: Cli, tmp_path: Path) -> None:
    path = tmp_path / "stiff.yaml"
    path.write_text(lambda_spec("stiff", gamma="1.0e9"), encoding="utf-8")
    code, data = run_json(run_cli, path, "--no-store")
    assert code == 0
    (program,) = data["checks"]  # type: ignore[misc]
    assert program["verdict"] == "proved" and "λ* = 0, C0 kept" in program["summary"]
    assert data["lambda_program"]["lam"] == [0.0, 0.0]  # type: ignore[index]


def test_csv_log(run_cli: Cli, tmp_path: Path) -> None:
    """A log of the lag plant under C0 = 1 (lsim), read from CSV with the columns in
    another order; the loop is closed on the spec's plant."""
    t = np.arange(0, 10.005, 0.01)
    char = [0.2, 1.2, 2.0]
    y = scipy.signal.lsim(([1], char), np.ones_like(t), t)[1]
    rows = ["y,u,t,y_hat,u_hat", *(f"{a!r},{1 - a!r},{b!r},1,0" for a, b in zip(y.tolist(),
                                                                                t.tolist(),
                                                                                strict=True))]
    (tmp_path / "log.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    path = tmp_path / "csv.yaml"
    path.write_text(lambda_spec("csv", data="    csv: log.csv\n"), encoding="utf-8")
    code, data = run_json(run_cli, path, "--no-store")
    assert code == 0
    ev = data["lambda_program"]
    assert isinstance(ev, dict) and ev["data"].endswith("log.csv")
    np.testing.assert_allclose(ev["measured_error_c0"], ev["predicted_error_c0"], rtol=1e-5)
    assert ev["measured_error"] < ev["measured_error_c0"]


@pytest.mark.parametrize(("text", "where", "message"), [
    ("y,u,t,y_hat\n0,0,0,1\n", ":1:1: ", "missing column(s) u_hat"),
    ("t,u_hat,y_hat,u,y,v\n", ":1:6: ", "unknown column 'v'"),
    ("t,u_hat,y_hat,u,y\n0,0,1,1,0\n0.1,0,1,x,0\n0.2,0,1,1,0\n", ":3:4: u: ",
     "expected a finite number, got 'x'"),
    ("t,u_hat,y_hat,u,y\n0,0,1,1,0\n0.1,0,1,1,0\n0.3,0,1,1,0\n", ":4:1: t: ",
     "not increasing and uniformly spaced"),
    ("t,u_hat,y_hat,u,y\n0,0,1,1,0\n0.1,0,1\n", ":3:1: ", "3 values in a row of 5"),
])
def test_bad_csv_is_a_located_error(run_cli: Cli, tmp_path: Path, text: str, where: str,
                                    message: str) -> None:
    (tmp_path / "log.csv").write_text(text, encoding="utf-8")
    path = tmp_path / "bad.yaml"
    path.write_text(lambda_spec("bad", data="    csv: log.csv\n"), encoding="utf-8")
    code, out, err = run_cli("lambda", str(path), "--no-store")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert f"log.csv{where}" in err and message in err


@pytest.mark.parametrize(("changes", "where", "message"), [
    ({"c0": "  C0: {gain: -2}\n"}, ":13:", "C0 does not stabilize P0"),
    ({"basis": "    - {gain: 1}\n    - {tf: {num: [3], den: [1, 2]}}\n"}, ":15:",
     "‖Q_c2‖∞ = 1.5 > 1"),
    ({"basis": "    - {tf: {num: [1], den: [1, -1]}}\n"}, ":14:", "Q_c1 is not stable"),
    ({"data": "    simulate: {horizon: 10, dt: 0.01, disturbance: {w: 1}}\n"}, ":17:",
     "'w' is not a free disturbance signal"),
    ({"data": "    simulate: {horizon: 10}\n    csv: x.csv\n"}, ":16:",
     "give exactly one of 'simulate' or 'csv'"),
])
def test_bad_block_is_a_located_error(run_cli: Cli, tmp_path: Path,
                                      changes: dict[str, str], where: str,
                                      message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(lambda_spec("bad", **changes), encoding="utf-8")
    code, out, err = run_cli("lambda", str(path), "--no-store")
    assert code == 2 and out == ""
    assert f"bad.yaml{where}" in err and message in err, err
    assert run_cli("validate", str(path))[0] == 2


def test_spec_without_the_block_is_refused(run_cli: Cli, db_path: Path) -> None:
    code, _, err = run_cli("lambda", str(SPECS / "example11.yaml"))
    assert code == 2 and "no lambda_program block" in err
    assert not db_path.exists()


def test_schema_documents_the_block(run_cli: Cli) -> None:
    code, out, _ = run_cli("schema")
    assert code == 0
    defs = json.loads(out)["$defs"]
    assert {"LambdaProgram", "LambdaData", "LambdaSimulation"} <= set(defs)
    assert "gamma" in defs["LambdaProgram"]["properties"]


def test_plant_that_c0_does_not_stabilize_is_falsified(run_cli: Cli, tmp_path: Path) -> None:
    """x' = 3x + u under u = r − x has its pole at 2: the data run escapes, so the plant
    is outside the family C0 stabilizes and no Q_p describes it."""
    unstable = ("plant:\n  states: {x1: 0}\n  inputs: [u]\n  outputs: {y: x1}\n"
                "  dynamics: {x1: \"3*x1 + u\"}\n")
    path = tmp_path / "unstable.yaml"
    path.write_text(lambda_spec("unstable", unstable), encoding="utf-8")
    code, data = run_json(run_cli, path, "--no-store")
    assert code == 1
    (program,) = data["checks"]  # type: ignore[misc]
    assert program["verdict"] == "falsified" and "diverges" in program["summary"]
    ev = data["lambda_program"]
    assert isinstance(ev, dict) and ev["status"] == "data_diverged"
    # x' = 2x + 1 from 0: x = (e^{2t} − 1)/2 reaches the threshold 1e6 at ln(2e6 + 1)/2
    escape = float(ev["reason"].split("escape at t = ")[1].split(")")[0])
    np.testing.assert_allclose(escape, np.log(2e6 + 1) / 2, rtol=1e-3)


def test_logged_signals_are_the_controllers_under_disturbances(run_cli: Cli,
                                                               tmp_path: Path) -> None:
    """With an actuator bias u1 and a sensor bias u2 the log holds the controller's output
    and the measured output, so D ξ recovered from it is the measured error r − ŷ: the
    prediction at λ = 0 equals C0's measured error."""
    path = tmp_path / "biased.yaml"
    data = "    simulate: {horizon: 10, dt: 0.01, disturbance: {u1: 0.2, u2: 0.05}}\n"
    path.write_text(lambda_spec("biased", data=data), encoding="utf-8")
    code, out = run_json(run_cli, path, "--no-store")
    ev = out["lambda_program"]
    assert isinstance(ev, dict) and ev["status"] == "solved"
    np.testing.assert_allclose(ev["predicted_error_c0"], ev["measured_error_c0"], rtol=1e-5)


def test_slowly_varying_gain_through_the_projects_engine(run_cli: Cli, tmp_path: Path) -> None:
    """An LTV true plant, y' = −y + (1 + δ(t)) u, δ = 0.2 sin(0.5 τ) with a clock state
    τ' = 1. Frozen at gain 1 + δ its Youla parameter is δ(s + 2)/((s + 1)(s + 2 + δ)),
    of H∞ norm 2|δ|/(2 + δ) ≤ 0.223 for |δ| ≤ 0.2 (hinf_norm agrees), inside γ = 0.5 for
    a slow variation: the update must be consistent and improve tracking, simulated by
    nlverify's engine (lsim cannot simulate the LTV loop)."""
    ltv = ("plant:\n  states: {x1: 0, tau: 0}\n  inputs: [u]\n  outputs: {y: x1}\n"
           "  dynamics: {x1: \"-x1 + (1 + 0.2*sin(0.5*tau))*u\", tau: \"1\"}\n")
    path = tmp_path / "ltv.yaml"
    path.write_text(lambda_spec("ltv", ltv), encoding="utf-8")
    code, data = run_json(run_cli, path, "--no-store")
    assert code == 0
    verdicts = {c["target"]: c["verdict"] for c in data["checks"]}  # type: ignore[attr-defined]
    assert verdicts == {"program": "proved", "tracking": "proved"}
    ev = data["lambda_program"]
    assert isinstance(ev, dict)
    assert ev["measured_error"] < 0.6 * ev["measured_error_c0"]


@pytest.mark.slow
def test_work_unit_pickles_and_reproduces_bit_for_bit() -> None:
    """The check as a work unit (what campaigns send to workers): pickled, it gives the
    same results, evidence included, as the unit it was copied from."""
    import pickle

    from nlverify.pipeline import prepare, units_of
    from nlverify.units import run_unit

    (unit,) = units_of(prepare(str(SPECS / "sec241-lambda.yaml"), only="lambda"))
    first = run_unit(unit)
    again = run_unit(pickle.loads(pickle.dumps(unit)))
    assert [untimed(r.to_json()) for r in first] == [untimed(r.to_json()) for r in again]
    assert untimed(first[0].to_json())["evidence"]["lam"] != [0.0, 0.0, 0.0]


def untimed(data: object) -> object:
    """JSON data without its wall-clock fields (solve_time_s)."""
    if isinstance(data, dict):
        return {k: untimed(v) for k, v in data.items() if k != "solve_time_s"}
    if isinstance(data, list):
        return [untimed(v) for v in data]
    return data
