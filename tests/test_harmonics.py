"""The periodic disturbances (family and declared signal) and the ``harmonics`` check.

Truths: python-control's frequency response of the loop's sensitivity S = 1/(1 + CP)
(the reduction of y's harmonic k against a baseline controller is |S_base(jω_k)| /
|S(jω_k)| in dB, for a periodic output disturbance and for an input one), and the closed
form of an integrator driven by the declared signal.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import control
import numpy as np
import pytest

from .conftest import Cli

# P = 1/(s + 1), C = k + ki/s on e = r − y: S = s (s + 1) / (s² + (1 + k) s + ki).
LOOP = """
nlverify: 1
name: harmonics-pi
parameters: {k: 20, ki: 40}
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: "x OUTPUT"}
  dynamics: {x: "-x + u"}
controller:
  ode: {states: {xc: 0}, dynamics: {xc: "r - y"}, output: "k*(r - y) + ki*xc"}
disturbances:
  CHANNEL: {periodic: {f0: 2, amplitudes: [0.3, 0.1, 0.05], phases: [0, 1, 2]}}
reference: {step: 0}
checks:
  harmonics: {fundamental_hz: 2, count: 3, baseline: {set: {k: 3, ki: 4}}, settle: 6,
              periods: 2, dt: 0.005, engine: numpy, LIMIT}
"""
AMPLITUDES = np.array([0.3, 0.1, 0.05])
OMEGA = 2 * np.pi * 2.0 * np.arange(1, 4)
TOLERANCE_DB = 0.01  # RK4 at h = 5 ms and the transient left after 6 s: 6e-5 dB seen


def _gain(k: float, ki: float, plant: bool) -> np.ndarray:
    s = control.tf("s")
    sensitivity = s * (s + 1) / (s**2 + (1 + k) * s + ki)
    system = sensitivity / (s + 1) if plant else sensitivity
    return np.abs(system(1j * OMEGA))


def _spec(tmp_path: Path, *, channel: str, limit: str, name: str = "loop.yaml") -> Path:
    text = LOOP.replace("CHANNEL", channel).replace("LIMIT", limit).replace(
        "OUTPUT", "+ d" if channel == "d" else "")
    path = tmp_path / name
    path.write_text(text)
    return path


def _harmonics(run_cli: Cli, path: Path) -> tuple[dict[str, object], dict[str, object]]:
    code, out, err = run_cli("check", str(path), "--json")
    assert code in (0, 1), err
    data = json.loads(out)
    (result,) = [r for r in data["checks"] if r["check"] == "harmonics"]
    return data, result


def _levels_agree(result: dict[str, object], design: np.ndarray, truth: np.ndarray
                  ) -> dict[str, float]:
    """Each harmonic's level |a_k S(jω_k)| and its reduction against the baseline, as the
    frequency responses give them; returns the metrics."""
    metrics = result["metrics"]
    assert isinstance(metrics, dict)
    for k in range(1, 4):
        assert abs(metrics[f"harmonic{k}_reduction_db"] - truth[k - 1]) < TOLERANCE_DB
        own = 20 * np.log10(AMPLITUDES[k - 1] * design[k - 1])
        assert abs(metrics[f"harmonic{k}_db"] - own) < TOLERANCE_DB
    return metrics


def test_an_output_disturbance_is_reduced_by_the_ratio_of_the_sensitivities(
        run_cli: Cli, tmp_path: Path) -> None:
    design, baseline = _gain(20, 40, False), _gain(3, 4, False)
    truth = 20 * np.log10(baseline / design)
    path = _spec(tmp_path, channel="d", limit=f"min_reduction_db: {truth.min() - 1:.3f}")
    data, result = _harmonics(run_cli, path)
    metrics = _levels_agree(result, design, truth)
    for k in range(1, 4):  # r = 0: e = −y has the same spectrum
        assert abs(metrics[f"error_harmonic{k}_reduction_db"] - truth[k - 1]) < TOLERANCE_DB
    assert truth.min() > 0.5  # the controllers differ by more than the tolerance
    assert result["verdict"] == "no_counterexample"
    # the report draws the spectra, baseline and design side by side
    page = tmp_path / "page.html"
    code, _, err = run_cli("report", str(data["run_id"]), "-o", str(page))
    assert code == 0, err
    html = page.read_text()
    section = html[html.index("Harmonics"):]
    assert len(re.findall(r"<svg", section[:section.index("</section>")])) == 2
    assert "baseline: k = 3, ki = 4" in html


def test_an_input_disturbance_against_another_controller_below_a_limit_is_falsified(
        run_cli: Cli, tmp_path: Path) -> None:
    design, baseline = _gain(20, 40, True), _gain(3, 4, True)
    truth = 20 * np.log10(baseline / design)  # P cancels: the same |S| ratio
    limits = [truth[0] - 1, truth[1] + 1, truth[2] - 1]
    path = _spec(tmp_path, channel="u1",
                 limit=f"min_reduction_db: [{', '.join(f'{v:.3f}' for v in limits)}]")
    # the baseline as another controller block: C = 3 + 4/s
    path.write_text(path.read_text().replace("{set: {k: 3, ki: 4}}", (
        '{controller: {ode: {states: {xc: 0}, dynamics: {xc: "r - y"}, '
        'output: "3*(r - y) + 4*xc"}}}')))
    _, result = _harmonics(run_cli, path)
    _levels_agree(result, design, truth)
    assert result["verdict"] == "falsified"
    assert "harmonic 2 is reduced by" in str(result["summary"])


INTEGRATOR = """
nlverify: 1
name: periodic-integrator
plant:
  states: {x: 0}
  inputs: [u]
  outputs: {y: "x"}
  dynamics: {x: "w + 0*u"}
controller: {gain: 0}
disturbances:
  w: {periodic: {f0: 1.5, amplitudes: [0.4, -0.2, 0.1], phases: [0.3, 0, 2.5]}}
"""


@pytest.mark.parametrize("engine", ["numpy", "reference"])  # fast: the same kernel sines
def test_every_engine_applies_the_declared_signal(run_cli: Cli, tmp_path: Path,
                                                  engine: str) -> None:
    from nlverify.sim.disturbances import declared
    from nlverify.sim.engine import SimulationSettings, simulate_batch

    from .conftest import system_of

    path = tmp_path / "integrator.yaml"
    path.write_text(INTEGRATOR)
    system = system_of(path)
    assert system.loop.w_bound.tolist() == [0.0, 0.0, pytest.approx(0.7)]  # u1, u2, w
    result = simulate_batch(system, declared(system.channels),
                            SimulationSettings(horizon=2.0, dt=0.002, keep=("0",)),
                            engine=engine)
    trace = result.traces["0"]
    # x(t) = Σ a_k (cos φ_k − cos(2π k f0 t + φ_k)) / (2π k f0)
    a, phi = np.array([0.4, -0.2, 0.1]), np.array([0.3, 0, 2.5])
    w = 2 * np.pi * 1.5 * np.arange(1, 4)
    exact = np.sum(a / w * (np.cos(phi) - np.cos(np.outer(trace.t, w) + phi)), axis=1)
    # RK4 quadrature at h = 2 ms of harmonics up to 28 rad/s: errors ~ 1e-11
    np.testing.assert_allclose(trace.x[:, 0], exact, atol=1e-9)


def test_the_periodic_family_draws_harmonics_within_the_bound(run_cli: Cli,
                                                              tmp_path: Path) -> None:
    from nlverify.sim.disturbances import from_cases

    path = _spec(tmp_path, channel="u1", limit="steady_tolerance_db: 0.1")
    code, out, err = run_cli("simulate", str(path), "--json", "--engine", "numpy",
                             "--disturbance", "periodic:fmin=2,fmax=3,harmonics=4", "-n", "4",
                             "--horizon", "0.05", "--seed", "5")
    assert code == 0, err
    trajectories = json.loads(out)["trajectories"]
    t = np.linspace(0.0, 1.0, 4001)
    fundamentals = set()
    for tr in trajectories:
        params = tr["disturbance"]["params"]
        frequency = np.array(params["frequency"])[:, 0]  # u1, the channel with a bound
        amplitude = np.array(params["amplitude"])[:, 0]
        f0 = frequency[0]
        assert 2.0 <= f0 <= 3.0
        np.testing.assert_allclose(frequency, f0 * np.arange(1, 5), rtol=1e-14)
        assert np.all(amplitude >= 0) and amplitude.sum() == pytest.approx(0.45, rel=1e-12)
        # the replayed case is that sum of sines, within the bound 0.45 (the declared sum)
        phase = np.array(params["phase"])[:, 0]
        formula = np.sum(amplitude * np.sin(2 * np.pi * np.outer(t, frequency) + phase), 1)
        batch = from_cases([tr["disturbance"]])
        values = np.array([batch.evaluate(s)[0, 0] for s in t])
        np.testing.assert_allclose(values, formula, atol=1e-14)
        assert np.max(np.abs(values)) <= 0.45 * (1 + 1e-12)
        fundamentals.add(f0)
    assert len(fundamentals) == 4  # one fundamental drawn per trajectory


SAMPLED = ('output: "k*(r - y) + ki*xc"}',
           'output: "k*(r - y) + ki*xc"}\n  sampling: {rate_hz: 10, method: rk4}')


@pytest.mark.parametrize(("change", "located", "message"), [
    (("fundamental_hz: 2,", "fundamental_hz: 0,"), "checks.harmonics.fundamental_hz",
     "greater than 0"),
    (("set: {k: 3, ki: 4}", "set: {gain_k: 1}"), "checks.harmonics.baseline.set.gain_k",
     "'gain_k' names nothing to set"),
    (("count: 3,", "count: 3, min_reduction_db: [1, 2],"), "checks.harmonics",
     "one number or one per harmonic"),
    (("{set: {k: 3, ki: 4}}", "{controller: {tf: {num: [1]}}}"),
     "checks.harmonics.baseline.controller", "tf.den: Field required"),
    (("{set: {k: 3, ki: 4}}", '{controller: {ode: {output: "q*e"}}}'),
     "checks.harmonics.baseline.controller", "the baseline controller does not build"),
    (("{periodic:", "{bound: 0.4, periodic:"), "disturbances.u1", "above its bound 0.4"),
    # harmonic 3 of 2 Hz against a controller sampled at 10 Hz (Nyquist 5 Hz)
    (SAMPLED, "checks.harmonics.count", "harmonic 3 of 2 Hz is at 6 Hz, not below"),
])
def test_bad_input_is_one_located_line(run_cli: Cli, tmp_path: Path,
                                       change: tuple[str, str], located: str,
                                       message: str) -> None:
    text = LOOP.replace("CHANNEL", "u1").replace("LIMIT", "steady_tolerance_db: 0.1").replace(
        " OUTPUT", "")
    assert change[0] in text
    path = tmp_path / "bad.yaml"
    path.write_text(text.replace(*change))
    code, out, err = run_cli("check", str(path))
    lines = [line for line in (out + err).splitlines() if line.strip()]
    assert code == 2, out + err
    assert len(lines) == 1 and re.match(rf"error: {re.escape(str(path))}:\d+:\d+: "
                                        rf"{re.escape(located)}", lines[0]), lines
    assert message in lines[0]
