"""`nlverify linear`, the `requirements` check and `{from: FILE}` LTI operators, through
the CLI, against closed forms and python-control / scipy computed here independently.

The loop of most tests is L = k/(s(s+1)(s+2)) (P = 1/(s(s+1)(s+2)), u = k(r − y)): its
phase crossover is ω = √2 with |L| = k/6 there, so the gain margin is 6/k exactly; the
gain crossover solves |L(jω)| = 1 (scipy brentq), the phase margin is 180° + ∠L there.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import control
import numpy as np
import pytest
import scipy.optimize
import scipy.signal

from tests.conftest import Cli

K = 2.0
DEN = [1.0, 3.0, 2.0, 0.0]  # s (s + 1) (s + 2)


def loop_spec(tmp_path: Path, *, P: str = f"{{tf: {{num: [1], den: {DEN}}}}}",
              controller: str = f"{{gain: {K}}}", sampling: str = "", checks: str = "",
              name: str = "loop") -> Path:
    """An 𝓛 plant with M = identity and F = 0 (the plant is P) under an LTI controller."""
    text = (f"nlverify: 1\nname: {name}\nplant:\n  class: L\n  M: identity\n  P: {P}\n"
            f"  F: [\"0\"]\ncontroller:\n  {controller.strip('{}')}\n{sampling}"
            "reference: {step: 1.0}\n"
            "disturbances:\n  u1: {bound: 0.1}\n  u2: {bound: 0.1}\n" + checks)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def linear_json(run_cli: Cli, *args: str) -> dict[str, Any]:
    code, out, err = run_cli("linear", *args, "--json")
    assert code == 0, err
    data: dict[str, Any] = json.loads(out)
    return data


def L_of(w: float) -> complex:
    s = 1j * w
    return complex(K / (s * (s + 1) * (s + 2)))


def test_margins_of_the_third_order_loop_match_the_closed_forms(run_cli: Cli,
                                                                  tmp_path: Path) -> None:
    data = linear_json(run_cli, str(loop_spec(tmp_path)))
    f = data["figures"]
    # x*: y = r = 1 at rest (scipy's realization has y = xp3)
    assert data["domain"] == "continuous" and data["equilibrium"] == {
        "xp1": 0.0, "xp2": 0.0, "xp3": 1.0}
    assert f["gain_margin"] == pytest.approx(6 / K, rel=1e-9)
    assert f["phase_crossover"] == pytest.approx(math.sqrt(2), rel=1e-9)
    wgc = scipy.optimize.brentq(lambda w: abs(L_of(w)) - 1, 1e-3, 10, xtol=1e-14)
    pm = 180 + math.degrees(np.angle(L_of(wgc)))
    assert f["gain_crossover"] == pytest.approx(wgc, rel=1e-8)
    assert f["phase_margin_deg"] == pytest.approx(pm, rel=1e-8)
    assert f["delay_margin"] == pytest.approx(math.radians(pm) / wgc, rel=1e-8)
    # Ms = max |S| and the balanced disk margin 1/max|S - 1/2| (skew 0): scipy's bounded
    # minimizer from a fine grid's best point
    grid = np.logspace(-3, 3, 200_001)
    S = 1 / (1 + np.array([L_of(w) for w in grid[::50]]))
    w0 = grid[::50][int(np.argmax(abs(S)))]
    peak = -scipy.optimize.minimize_scalar(lambda w: -abs(1 / (1 + L_of(w))),
                                           bounds=(w0 / 1.1, w0 * 1.1), method="bounded",
                                           options={"xatol": 1e-12}).fun
    assert f["sensitivity_peak"] == pytest.approx(peak, rel=1e-6)
    w1 = grid[::50][int(np.argmax(abs(S - 0.5)))]
    alpha = 1 / -scipy.optimize.minimize_scalar(
        lambda w: -abs(1 / (1 + L_of(w)) - 0.5), bounds=(w1 / 1.1, w1 * 1.1),
        method="bounded", options={"xatol": 1e-12}).fun
    assert f["disk_margin"] == pytest.approx(alpha, rel=1e-4)  # on a 4000-point grid
    # bandwidth of T = k/(s^3 + 3s^2 + 2s + k), python-control's: |T(jω)| = -3 dB exactly
    def T(w: float) -> float:
        return abs(K / ((1j * w) ** 3 + 3 * (1j * w) ** 2 + 2j * w + K))

    assert f["bandwidth"] == pytest.approx(
        scipy.optimize.brentq(lambda w: T(w) - 10 ** (-3 / 20), 0.1, 10, xtol=1e-14),
        rel=1e-6)
    poles = np.roots([1, 3, 2, K])
    assert np.sort_complex(np.array([complex(*p) for p in f["closed_loop_poles"]])) == \
        pytest.approx(np.sort_complex(poles), abs=1e-9)
    assert f["stable"] is True


def test_step_figures_match_an_independent_step_response(run_cli: Cli,
                                                         tmp_path: Path) -> None:
    step = linear_json(run_cli, str(loop_spec(tmp_path)))["figures"]["step"]
    t = np.linspace(0, 60, 600_001)
    _, y = scipy.signal.step(([K], [1, 3, 2, K]), T=t)
    assert step["steady_state_error"] == pytest.approx(0, abs=1e-12)  # type 1 loop
    # python-control's grid sees the peak to within its step: the overshoot to O(h²)
    assert step["overshoot"] == pytest.approx(y.max() - 1, rel=1e-3)
    assert step["overshoot"] <= y.max() - 1 + 1e-12  # a grid value is a response value
    outside = np.nonzero(np.abs(y - 1) > 0.02)[0]
    settling = t[outside[-1] + 1]
    assert settling - step["grid_step"] <= step["settling_time"] <= \
        settling + step["grid_step"]


def test_plot_and_text_output(run_cli: Cli, tmp_path: Path) -> None:
    svg = tmp_path / "loop.svg"
    code, out, err = run_cli("linear", str(loop_spec(tmp_path)), "--plot", str(svg))
    assert code == 0, err
    text = svg.read_text(encoding="utf-8")
    assert text.lstrip().startswith("<?xml") and "<svg" in text and "Nyquist" in text
    flat = " ".join(out.split())
    assert "gain margin" in flat and "3 (9.54 dB)" in flat
    assert f"plot written to {svg}" in flat
    code, _, err = run_cli("linear", str(loop_spec(tmp_path)), "--plot", "x.png")
    assert code == 2 and "*.svg" in err and len(err.strip().splitlines()) == 1


def test_sampled_loop_is_the_discrete_loop(run_cli: Cli, tmp_path: Path) -> None:
    rate = 10.0
    # the gain k from a file (a state-space with no states), beside the spec's sampling
    (tmp_path / "k.json").write_text(json.dumps({"A": [], "B": [], "C": [], "D": [[K]]}))
    spec = loop_spec(tmp_path, controller="{from: k.json}",
                     sampling=f"  sampling: {{rate_hz: {rate:g}, method: zoh}}\n")
    data = linear_json(run_cli, str(spec))
    assert data["domain"] == "discrete" and data["dt"] == pytest.approx(1 / rate)
    # the truth: the plant under the hold by scipy's cont2discrete, times the gain
    A, B, C, D = scipy.signal.tf2ss([1.0], DEN)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), 1 / rate, method="zoh")
    Ld = K * control.ss(Ad, Bd, Cd, Dd, 1 / rate)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.ss2tf(Ld), method="poly")
    f = data["figures"]
    assert f["gain_margin"] == pytest.approx(gm, rel=1e-6)
    assert f["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
    assert f["gain_crossover"] == pytest.approx(wgc, rel=1e-6)
    z = np.linalg.eigvals(control.feedback(Ld, 1).A)
    assert np.sort_complex(np.array([complex(*p) for p in f["closed_loop_poles"]])) == \
        pytest.approx(np.sort_complex(z), abs=1e-9)
    # the step response at the samples: overshoot of the discrete closed loop
    _, y = control.step_response(control.feedback(Ld, 1), T=np.arange(0, 400) / rate)
    assert f["step"]["overshoot"] == pytest.approx(float(np.max(y)) - 1, rel=1e-6)


def test_export_round_trips_through_python_control(run_cli: Cli, tmp_path: Path) -> None:
    out = tmp_path / "lin.json"
    first = linear_json(run_cli, str(loop_spec(tmp_path)), "--export", str(out))
    document = json.loads(out.read_text(encoding="utf-8"))
    assert document["format"] == "nlverify-lti/1"
    systems = {k: control.ss(v["A"], v["B"], v["C"], v["D"], v["dt"])
               for k, v in document.items() if isinstance(v, dict) and "A" in v}
    assert set(systems) == {"plant", "controller", "loop", "closed_loop"}
    P = control.tf([1.0], DEN)
    omega = np.logspace(-2, 2, 7)

    def response(sys: Any) -> np.ndarray:
        return np.asarray(control.frequency_response(sys, omega).complex).reshape(-1)

    assert response(systems["plant"]) == pytest.approx(response(P), rel=1e-12)
    assert response(systems["loop"]) == pytest.approx(response(K * P), rel=1e-12)
    assert response(systems["closed_loop"]) == pytest.approx(
        response(control.feedback(K * P, 1)), rel=1e-10)
    # the controller as it acts: u = -k yhat + k r
    assert systems["controller"].D.tolist() == [[-K, K]]
    # and back into a spec: the plant read from the export gives the same figures
    again = loop_spec(tmp_path, P="{from: lin.json, system: plant}", name="again")
    second = linear_json(run_cli, str(again))
    for key in ("gain_margin", "phase_margin_deg", "sensitivity_peak", "bandwidth"):
        assert second["figures"][key] == pytest.approx(first["figures"][key], rel=1e-9)


def test_a_plant_file_written_with_python_control_json_and_npz(run_cli: Cli,
                                                              tmp_path: Path) -> None:
    sys = control.ss(control.tf([3.0], [1.0, 2.0, 1.0]))
    (tmp_path / "plant.json").write_text(json.dumps(
        {"A": sys.A.tolist(), "B": sys.B.tolist(), "C": sys.C.tolist(), "dt": 0}))
    np.savez(tmp_path / "plant.npz", A=sys.A, B=sys.B, C=sys.C, D=sys.D)
    # L = 3/(s+1)^2 (k = 1): no phase crossover, |L| = 1 at ω = √2
    for file in ("plant.json", "plant.npz"):
        spec = loop_spec(tmp_path, P=f"{{from: {file}}}", controller="{gain: 1}",
                         name=file.replace(".", "_"))
        f = linear_json(run_cli, str(spec))["figures"]
        assert f["gain_margin"] == "inf"
        assert f["gain_crossover"] == pytest.approx(math.sqrt(2), rel=1e-9)
        assert f["phase_margin_deg"] == pytest.approx(
            180 - 2 * math.degrees(math.atan(math.sqrt(2))), rel=1e-9)
        assert f["step"]["steady_state_error"] == pytest.approx(1 / 4, rel=1e-9)


@pytest.mark.parametrize(("content", "words"), [
    (None, "no such file 'p.json'"),
    ("{not json", "is not JSON (line 1"),
    ('{"A": [[0]], "C": [[1]]}', "has no B"),
    ('{"A": [[0]], "B": [[1]], "C": [[1]], "dt": 0.1}', "discrete-time system (dt = 0.1)"),
    ('{"A": [[0]], "B": [["x"]], "C": [[1]]}', "B must be a list of rows"),
    ('{"A": [[0, 1]], "B": [[1]], "C": [[1]]}', "A must be square"),
])
def test_a_bad_lti_file_is_one_located_line(run_cli: Cli, tmp_path: Path,
                                            content: str | None, words: str) -> None:
    if content is not None:
        (tmp_path / "p.json").write_text(content)
    spec = loop_spec(tmp_path, P="{from: p.json}")
    code, out, err = run_cli("linear", str(spec))
    assert code == 2 and not out
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert words in err
    assert f"{spec}:6:" in err  # the line of P


def test_the_spec_hash_covers_the_files_it_reads(run_cli: Cli, tmp_path: Path) -> None:
    import hashlib

    def hash_of(spec: Path) -> str:
        code, out, err = run_cli("validate", str(spec), "--json")
        assert code == 0, err
        return str(json.loads(out)["valid"][0]["hash"])

    plain = loop_spec(tmp_path, name="plain")
    assert hash_of(plain) == hashlib.sha256(plain.read_bytes()).hexdigest()
    file = tmp_path / "p.json"
    file.write_text(json.dumps({"A": [[-1]], "B": [[1]], "C": [[1]]}))
    spec = loop_spec(tmp_path, P="{from: p.json}")
    first = hash_of(spec)
    file.write_text(json.dumps({"A": [[-2]], "B": [[1]], "C": [[1]]}))
    assert hash_of(spec) != first


def test_a_missing_system_names_those_the_file_has(run_cli: Cli, tmp_path: Path) -> None:
    (tmp_path / "two.json").write_text(json.dumps(
        {"plant": {"A": [[-1]], "B": [[1]], "C": [[1]]}, "loop": {"A": [], "B": [],
                                                                   "C": [], "D": [[1]]}}))
    spec = loop_spec(tmp_path, P="{from: two.json, system: plnt}")
    code, _, err = run_cli("validate", str(spec))
    assert code == 2 and "has no system 'plnt' (it has: loop, plant)" in err
    assert "plant.P.system" in err


def test_loops_without_margins_say_why(run_cli: Cli, tmp_path: Path) -> None:
    spec = tmp_path / "kink.yaml"  # x' = -x + u, u = -|y| with x* = 0: on the kink of |y|
    spec.write_text("nlverify: 1\nname: kink\nplant:\n  states: {x: 0}\n  outputs: {y: x}\n"
                    "  dynamics: {x: \"-x + u\"}\ncontroller:\n  map: \"-abs(e)\"\n")
    code, out, _ = run_cli("linear", str(spec), "--json")
    data = json.loads(out)
    assert code == 3 and data["figures"] is None and "kink" in data["reason"]
    mimo = tmp_path / "mimo.yaml"
    mimo.write_text("nlverify: 1\nname: mimo\nplant:\n  states: {x1: 0, x2: 0}\n"
                    "  inputs: [v1, v2]\n  outputs: {y1: x1, y2: x2}\n"
                    "  dynamics: {x1: \"-x1 + v1\", x2: \"-x2 + v2\"}\n"
                    "controller: {gain: [[1, 0], [0, 1]]}\n")
    code, out, err = run_cli("linear", str(mimo))
    assert code == 3, err
    assert "loops with one input u only" in " ".join(out.split())


def test_requirements_check_judges_the_step_response(run_cli: Cli, tmp_path: Path) -> None:
    checks = ("checks:\n  requirements: {overshoot: 0.1, settling_time: 20, rise_time: 0.5,"
              " steady_state_error: 0.01}\n")
    code, out, err = run_cli("check", str(loop_spec(tmp_path, checks=checks)), "--json",
                             "--no-store")
    by = {r["target"]: r for r in json.loads(out)["checks"]}
    t = np.linspace(0, 60, 600_001)
    _, y = scipy.signal.step(([K], [1, 3, 2, K]), T=t)
    settling = t[np.nonzero(np.abs(y - 1) > 0.02)[0][-1] + 1]
    rise = t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]
    # the truth, from scipy: overshoot 38.9 % > 10 %, settling 16.0 <= 20, rise 1.59 > 0.5
    assert y.max() - 1 > 0.1 and settling < 20 and rise > 0.5
    assert by["overshoot"]["verdict"] == "falsified"
    assert by["settling_time"]["verdict"] == "no_counterexample"
    assert by["rise_time"]["verdict"] == "falsified"
    assert by["steady_state_error"]["verdict"] == "no_counterexample"
    assert code == 1, err
    code, _, err = run_cli("check", str(loop_spec(tmp_path, checks="checks:\n  requirements: {}\n",
                                                  name="none")))
    assert code == 2 and "give at least one requirement" in err
    # top-level requirements: add the check after the spec's own
    top = loop_spec(tmp_path, checks="checks: [structure]\nrequirements: {overshoot: 0.5}\n",
                    name="top")
    code, out, err = run_cli("check", str(top), "--json", "--no-store")
    assert code == 0, err
    assert [(r["check"], r["target"], r["verdict"]) for r in json.loads(out)["checks"]][-1] \
        == ("requirements", "overshoot", "no_counterexample")  # 38.9 % <= 50 %
    twice = loop_spec(tmp_path, checks="checks: {requirements: {overshoot: 0.5}}\n"
                      "requirements: {overshoot: 0.5}\n", name="twice")
    code, _, err = run_cli("validate", str(twice))
    assert code == 2 and "given twice" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli("validate", str(loop_spec(
        tmp_path, checks="requirements: {overshot: 0.1}\n", name="typo")))
    assert code == 2 and "did you mean 'overshoot'?" in err and "typo.yaml:14:" in err  # its line


def test_requirements_relative_to_a_zero_final_value_are_inconclusive(
        run_cli: Cli, tmp_path: Path) -> None:
    # L = s/((s+1)(s+2)): r → y = s/(s^2 + 4s + 2) has DC gain 0, so no overshoot exists
    spec = loop_spec(tmp_path, P="{tf: {num: [1, 0], den: [1, 3, 2]}}",
                     controller="{gain: 1}",
                     checks="requirements: {overshoot: 0.1, steady_state_error: 0.5}\n")
    code, out, _ = run_cli("check", str(spec), "--json", "--no-store")
    by = {r["target"]: r for r in json.loads(out)["checks"] if r["check"] == "requirements"}
    assert by["overshoot"]["verdict"] == "inconclusive"
    assert "relative to the final value" in by["overshoot"]["summary"]
    assert by["steady_state_error"]["verdict"] == "falsified"  # |1 - 0| = 1 > 0.5
    assert code == 1
    f = linear_json(run_cli, str(spec))["figures"]
    assert f["bandwidth"] is None and f["step"]["overshoot"] is None  # none exists


def test_a_nonlinear_plant_is_linearized_at_its_equilibrium(run_cli: Cli,
                                                           tmp_path: Path) -> None:
    """x' = -x + u + 0.1 sin x under a PI controller sampled by tustin at 5 Hz: at
    y = r = 0.5 the plant is 1/(s - a), a = -1 + 0.1 cos 0.5; the truth is python-control's
    sample_system of that plant (zoh) and of the controller (tustin)."""
    spec = tmp_path / "pi.yaml"
    spec.write_text("nlverify: 1\nname: pi\nplant:\n  states: {x: 0}\n  outputs: {y: x}\n"
                    "  dynamics: {x: \"-x + u + 0.1*sin(x)\"}\ncontroller:\n"
                    "  tf: {num: [2, 1], den: [1, 0]}\n"
                    "  sampling: {rate_hz: 20, method: tustin}\nreference: {step: 0.5}\n")
    data = linear_json(run_cli, str(spec), "--set", "rate_hz=5")
    assert data["equilibrium"]["x"] == pytest.approx(0.5, abs=1e-12)
    a = -1 + 0.1 * math.cos(0.5)
    Ld = control.sample_system(control.tf([2, 1], [1, 0]), 0.2, "tustin") * \
        control.sample_system(control.tf([1], [1, -a]), 0.2, "zoh")
    _, pm, sm, _, wgc, _ = control.stability_margins(Ld, method="poly")
    f = data["figures"]
    assert f["gain_margin"] == "inf"
    assert f["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
    assert f["gain_crossover"] == pytest.approx(wgc, rel=1e-6)
    assert f["sensitivity_peak"] == pytest.approx(1 / sm, rel=1e-6)
    z = control.poles(control.feedback(Ld, 1))
    assert np.sort_complex(np.array([complex(*p) for p in f["closed_loop_poles"]])) == \
        pytest.approx(np.sort_complex(z), abs=1e-9)


def test_state_feedback_is_broken_at_its_one_plant_input(run_cli: Cli,
                                                         tmp_path: Path) -> None:
    """A double integrator with both states measured, u = 4 (r - y) - 2 v: at the plant
    input L = (2 s + 4)/s², one loop whatever the number of measurements."""
    spec = tmp_path / "sf.yaml"
    spec.write_text("nlverify: 1\nname: sf\nplant:\n  states: {x1: 0, x2: 0}\n"
                    "  outputs: {y: x1, v: x2}\n  dynamics: {x1: x2, x2: u}\n"
                    "controller: {gain: [[4, 2]]}\nreference: {step: 1.0}\n")
    f = linear_json(run_cli, str(spec))["figures"]
    gm, pm, sm, _, wgc, _ = control.stability_margins(control.tf([2, 4], [1, 0, 0]))
    assert f["gain_margin"] == "inf" and gm == math.inf
    assert f["phase_margin_deg"] == pytest.approx(pm, rel=1e-9)
    assert f["gain_crossover"] == pytest.approx(wgc, rel=1e-9)
    assert f["sensitivity_peak"] == pytest.approx(1 / sm, rel=1e-6)
    # r → y = 4/(s² + 2 s + 4): ζ = 1/2, overshoot e^{-πζ/√(1-ζ²)}
    assert f["step"]["overshoot"] == pytest.approx(math.exp(-math.pi / math.sqrt(3)), rel=1e-3)


def test_the_schema_accepts_lti_files_and_requirements(run_cli: Cli, tmp_path: Path) -> None:
    import jsonschema

    from nlverify.spec.yamlsafe import load_yaml

    code, out, _ = run_cli("schema")
    assert code == 0
    validator = jsonschema.Draft202012Validator(json.loads(out))
    spec = loop_spec(tmp_path, P="{from: lin.json, system: plant}",
                     controller="{from: k.json}",
                     checks="requirements: {overshoot: 0.1, settling_time: 2}\n")
    data, _ = load_yaml(spec.read_bytes(), str(spec))
    assert not [e.message for e in validator.iter_errors(data)]
    data["requirements"]["overshot"] = 0.1
    assert list(validator.iter_errors(data))
