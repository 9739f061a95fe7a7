"""`nlverify design damping` through the CLI: the written spec validates and checks, the
montecarlo check finds the designed loop tracking where the undamped law (δ = 0) fails,
and bad input is refused with one line, exit 2, nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import SPECS

MONTECARLO = ("checks:\n  montecarlo: {samples: 12, horizon: 10, tracking: {final: 0.05}, "
              "optimizer_iterations: 0, families: [constant, vertex, sinusoid]}\n")

# the report's example, with a lighter montecarlo check than the catalog spec's
REPORT = ("nlverify: 1\nname: report-example\nplant:\n  states: {y: 0}\n  outputs: {y: y}\n"
          "  dynamics: {y: \"u + (y + d1)**2 + d2\"}\ncontroller: {map: \"-y**2 - (y - r)\"}\n"
          "disturbances: {d1: {bound: 1.0}, d2: {bound: 1.0}}\nreference: {step: 1.0}\n"
          + MONTECARLO)

SECOND = ("nlverify: 1\nname: second-order\nplant:\n  states: {x1: 0, x2: 0}\n"
          "  outputs: {x1: x1, x2: x2}\n"
          "  dynamics: {x1: \"x2\", x2: \"x1*x2 + (x1 + d1)**2 + (1 + x1**2)*u\"}\n"
          "controller: {map: \"0\"}\ndisturbances: {d1: {bound: 0.5}, u1: {bound: 0.2}}\n"
          "reference: {step: 1.0}\n" + MONTECARLO)


def _write(tmp_path: Path, text: str, name: str = "in.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_design_writes_a_spec_that_validates_and_says_what_was_designed(run_cli,
                                                                       tmp_path) -> None:
    out = tmp_path / "damped.yaml"
    source = SPECS / "sec233-nonlinear-damping.yaml"
    before = source.read_bytes()
    code, stdout, err = run_cli("design", "damping", str(source), "-o", str(out))
    assert code == 0, err
    assert f"written to {out}" in stdout
    assert source.read_bytes() == before
    text = out.read_text()
    header = [line for line in text.splitlines() if line.startswith("#")]
    assert any(line.startswith("# K = [1] (LQR with Q = I, R = 1)") for line in header)
    assert any("P = [[0.5]]" in line for line in header)
    assert any(line.startswith("# phi(x) = 2.000000002 + 2.000000002*abs(y)")
               for line in header)
    assert "\nexpect:" not in text
    code, stdout, err = run_cli("validate", str(out))
    assert code == 0, err
    assert "sec233-nonlinear-damping-damping" in stdout


def test_design_json_and_pole_placement(run_cli, tmp_path) -> None:
    src = _write(tmp_path, SECOND)
    out = tmp_path / "damped.yaml"
    code, stdout, err = run_cli("design", "damping", str(src), "-o", str(out),
                                "--poles=-1+1j,-1-1j", "--json")
    assert code == 0, err
    data = json.loads(stdout)
    # (s + 1)² + 1 = s² + 2s + 2: K = (2, 2) for the chain of integrators
    assert data["K"] == pytest.approx([2.0, 2.0], rel=1e-12)
    poles = sorted((complex(re, im) for re, im in data["poles"]), key=lambda z: z.imag)
    assert poles == pytest.approx([-1 - 1j, -1 + 1j], rel=1e-9)
    assert data["gain_parameter"] == "delta"
    assert out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("text", [REPORT, SECOND], ids=["report", "second-order"])
def test_montecarlo_tracks_with_damping_and_fails_without(run_cli, tmp_path, text) -> None:
    src = _write(tmp_path, text)
    out = tmp_path / "damped.yaml"
    code, _, err = run_cli("design", "damping", str(src), "-o", str(out))
    assert code == 0, err
    code, stdout, err = run_cli("check", str(out), "--no-store", "--json")
    assert code == 0, err
    [loop] = [c for c in json.loads(stdout)["checks"] if c["target"] == "loop"]
    assert loop["verdict"] == "no_counterexample"
    code, stdout, err = run_cli("check", str(out), "--no-store", "--json", "--set", "delta=0")
    assert code == 1, err
    [loop] = [c for c in json.loads(stdout)["checks"] if c["target"] == "loop"]
    assert loop["verdict"] == "falsified"


BAD = [
    ("two inputs", SECOND.replace("outputs: {x1: x1, x2: x2}",
                                  "inputs: [u, v]\n  outputs: {x1: x1, x2: x2}")
     .replace("(1 + x1**2)*u", "(1 + x1**2)*u + v").replace('map: \"0\"', 'map: [\"0\", \"0\"]'),
     "plant: the plant has 2 inputs"),
    ("not affine", SECOND.replace("(1 + x1**2)*u", "u**3"),
     "plant.dynamics.x2: not affine in the input u"),
    ("not linear", SECOND.replace('x1: "x2"', 'x1: "x2 + x1**2"'),
     "plant.dynamics.x1: not linear in x1"),
    ("unmeasured", SECOND.replace("outputs: {x1: x1, x2: x2}", "outputs: {x1: x1}"),
     "plant.outputs: the state x2 is not measured"),
    ("sensor noise", SECOND.replace("u1: {bound: 0.2}", "u2: {bound: [0.1, 0.1]}"),
     "disturbances.u2: the damping design assumes the states are measured exactly"),
    ("no bound", SECOND.replace("(x1 + d1)**2", "exp(x1*d1)"),
     "in.yaml:6:3: plant.dynamics: no bounding function φ_Δ"),
    ("beta vanishes", SECOND.replace("(1 + x1**2)*u", "(1 + x1)*u"),
     "changes sign or vanishes"),
    ("step reference needed", SECOND.replace("reference: {step: 1.0}",
                                             "reference: {expr: \"sin(t)\"}"),
     "reference: the damping design tracks a step reference"),
]


@pytest.mark.parametrize(("why", "text", "message"), BAD, ids=[b[0] for b in BAD])
def test_plants_outside_the_form_are_refused(run_cli, tmp_path, why, text, message) -> None:
    src = _write(tmp_path, text)
    out = tmp_path / "damped.yaml"
    code, stdout, err = run_cli("design", "damping", str(src), "-o", str(out))
    assert code == 2, (why, err)
    assert message in err, err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["in.yaml"]  # no temporary left behind


@pytest.mark.parametrize(("args", "message"), [
    (["--poles=-1"], "--poles: the plant has 2 state(s), so give 2 poles, got 1"),
    (["--poles=-1,1"], "every pole must have a negative real part"),
    (["--poles=-1+1j,-2"], "conjugate pairs"),
    (["--poles=-1,x"], "'x' is not a number"),
    (["--poles=-1,-2", "--lqr-q=1"], "not both"),
    (["--lqr-q=1,0"], "must be positive"),
    (["--gain-parameter", "x1"], "already uses 'x1'"),
])
def test_bad_options_are_refused(run_cli, tmp_path, args, message) -> None:
    src = _write(tmp_path, SECOND)
    out = tmp_path / "damped.yaml"
    code, _, err = run_cli("design", "damping", str(src), "-o", str(out), *args)
    assert code == 2, err
    assert message in err, err
    assert not out.exists()


def test_the_input_is_never_overwritten(run_cli, tmp_path) -> None:
    src = _write(tmp_path, SECOND)
    code, _, err = run_cli("design", "damping", str(src), "-o", str(src), "--force")
    assert code == 2
    assert "never overwrites its input" in err
    assert src.read_text() == SECOND
    other = _write(tmp_path, "keep me", "other.yaml")
    code, _, err = run_cli("design", "damping", str(src), "-o", str(other))
    assert code == 2
    assert "--force" in err
    assert other.read_text() == "keep me"


def test_help_teaches_the_form_and_the_law(run_cli) -> None:
    code, out, _ = run_cli("design", "damping", "--help")
    assert code == 0
    for text in ("alpha(x, d)", "sgn(xi' P B)", "--poles", "--lqr-q", "Example:",
                 "--set delta=0"):
        assert text in out
    code, out, _ = run_cli("design")
    assert code == 0 and "damping" in out
