"""The ℓ₁ gain ‖h‖₁ of a stable LTI block is an upper bound on the exact value, tight to
1e-7, whatever the time scales of its poles.

Exact values: closed forms (first order, a damped sinusoid summed over its half-periods,
sign-definite responses whose ℓ₁ norm is the DC gain), and for random blocks the integral
of the modal expansion h = Σ r_k e^{λ_k t} between its sign changes, in 40-digit mpmath.
"""

from __future__ import annotations

import json
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest
import scipy.signal

from nlverify.analysis.l1_norm import l1_norm
from nlverify.analysis.linear_gain import LinearBlock, incremental_gain

TIGHT = 1e-7  # stated γ <= exact (1 + TIGHT)


def gain_of(num: list[float], den: list[float]) -> float:
    A, B, C, D = scipy.signal.tf2ss(num, den)
    gamma = incremental_gain(LinearBlock(A, B, C, D))
    assert gamma is not None
    return gamma


def assert_bound(stated: float, exact: float, ratio: float = 1.0, tight: float = TIGHT
                 ) -> None:
    """stated >= exact, and within TIGHT plus the rounding of the poles themselves: a
    backward-stable eigen-decomposition moves a pole α by eps ‖A‖, so ‖h‖₁ ∝ 1/α is only
    known to about 2e-16 · ratio (‖A‖/α) relative, and the bound says so."""
    assert stated >= exact, (stated, exact)
    assert stated <= exact * (1 + tight + 1e-14 * ratio) + 1e-300, (stated, exact)


@pytest.mark.parametrize("a", [1e-8, 1e-3, 1.0, 1e3, 1e8])
def test_first_order_lag(a: float) -> None:
    # k/(s + a): h = k e^{-at}, ‖h‖₁ = |k|/a
    assert_bound(gain_of([-3.0], [1.0, a]), 3.0 / a)


def damped_sinusoid_l1(sigma: float, omega: float) -> mp.mpf:
    """‖h‖₁ of 1/((s + σ)² + ω²), h = e^{-σt} sin(ωt)/ω: each half-period integrates to
    ω(1 + q) e^{-σ kπ/ω}/(σ² + ω²) / ω with q = e^{-σπ/ω}, a geometric series."""
    s, w = mp.mpf(sigma), mp.mpf(omega)
    q = mp.exp(-s * mp.pi / w)
    return (1 + q) / ((s * s + w * w) * (1 - q))


@pytest.mark.parametrize(("sigma", "omega"), [(0.005, 0.999987), (1e-4, 1.0), (0.5, 3.0),
                                              (2e3, 1e3), (1e-9, 1e-6)])
def test_lightly_damped_pairs(sigma: float, omega: float) -> None:
    A, B, C, D = scipy.signal.zpk2ss([], [complex(-sigma, omega), complex(-sigma, -omega)],
                                     1.0)
    exact = float(damped_sinusoid_l1(sigma, omega))
    assert_bound(incremental_gain(LinearBlock(A, B, C, D)) or 0.0, exact, omega / sigma)


def test_the_issue_pair_is_127_325() -> None:
    exact = damped_sinusoid_l1(0.005, 0.999987)
    assert float(exact) == pytest.approx(127.325, abs=5e-4)


@pytest.mark.parametrize(("slow", "fast"), [(0.1, 100.0), (1e-3, 1e3), (1e-5, 1e5)])
def test_far_apart_real_poles(slow: float, fast: float) -> None:
    # slow·fast/((s + slow)(s + fast)): h >= 0, so ‖h‖₁ = H(0) = 1
    assert_bound(gain_of([slow * fast], list(np.poly([-slow, -fast]))), 1.0, fast / slow)


@pytest.mark.parametrize("order", [2, 3, 5])
def test_repeated_poles(order: int) -> None:
    # 1/(s + 1)^n: h = t^{n-1} e^{-t}/(n-1)! >= 0 and ‖h‖₁ = 1. A defective A has no modal
    # form: the Lyapunov coordinates' condition number widens the rounding margin to 1e-5.
    assert_bound(gain_of([1.0], list(np.poly([-1.0] * order))), 1.0, tight=1e-5)


def test_feedthrough_and_rows() -> None:
    # two outputs: row 1 = 2/(s + 1) + 0.5 (γ₁ = 2.5), row 2 = 1/(s + 4) (γ₂ = 0.25)
    block = LinearBlock(np.array([[-1.0, 0.0], [0.0, -4.0]]), np.array([[1.0], [1.0]]),
                        np.array([[2.0, 0.0], [0.0, 1.0]]), np.array([[0.5], [0.0]]))
    assert_bound(incremental_gain(block) or 0.0, 2.5)


def exact_l1(A: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """∫|h| from the modal expansion in 40 digits, integrated in closed form between the
    sign changes found on a grid of 16 points per time constant of the fastest pole
    (refined to 30 digits)."""
    mp.mp.dps = 30
    E, ER = mp.eig(mp.matrix(A.tolist()))
    ERinv = mp.inverse(ER)
    lam = list(E)
    res = [mp.fsum(c[i] * ER[i, k] for i in range(len(c))) *
           mp.fsum(ERinv[k, j] * b[j] for j in range(len(b))) for k in range(len(lam))]

    def h(t: mp.mpf) -> mp.mpf:
        return mp.re(mp.fsum(r * mp.exp(e * t) for r, e in zip(res, lam, strict=True)))

    def G(t: mp.mpf) -> mp.mpf:
        return mp.re(mp.fsum(r / e * mp.exp(e * t) for r, e in zip(res, lam, strict=True)))

    w = np.linalg.eigvals(A)
    decay = float(np.min(-w.real))
    end = 50.0 / decay
    ts = np.linspace(0.0, end, int(end * float(np.max(np.abs(w))) * 16) + 2000)
    lam_f = np.array([complex(e) for e in lam])
    res_f = np.array([complex(r) for r in res])
    hv = np.real(np.exp(np.outer(ts, lam_f)) @ res_f)
    points = [mp.mpf(0)]
    for k in np.flatnonzero(np.sign(hv[:-1]) * np.sign(hv[1:]) < 0):
        points.append(mp.findroot(h, (mp.mpf(ts[k]), mp.mpf(ts[k + 1])), solver="anderson"))
    total = mp.fsum(abs(G(b_) - G(a_)) for a_, b_ in zip(points, points[1:], strict=False))
    return float(total + abs(G(points[-1])))


def test_random_blocks_against_the_modal_expansion() -> None:
    rng = np.random.default_rng(20261216)
    for _ in range(30):
        n = int(rng.integers(1, 5))
        poles: list[complex] = []
        while len(poles) < n:
            if n - len(poles) >= 2 and rng.random() < 0.5:
                re, im = -10 ** rng.uniform(-1.5, 1), 10 ** rng.uniform(-1, 1)
                poles += [complex(re, im), complex(re, -im)]
            else:
                poles.append(complex(-10 ** rng.uniform(-1, 1.5)))
        num = rng.normal(size=int(rng.integers(1, n + 1)))
        A, B, C, D = scipy.signal.tf2ss(num, np.real(np.poly(poles)))
        stated = l1_norm(A, B[:, 0], C[0])
        assert stated is not None
        assert_bound(stated, exact_l1(A, B[:, 0], C[0]))


@pytest.mark.parametrize(("zpk", "exact"), [
    pytest.param("{zeros: [], poles: [[-0.005, 0.999987]], gain: 1.0}",
                 damped_sinusoid_l1(0.005, 0.999987), marks=pytest.mark.slow),  # 10 s
    ("{zeros: [], poles: [-0.1, -100], gain: 10.0}", 1.0)])
def test_incremental_controller_is_proved_with_the_exact_gain(run_cli, tmp_path: Path,
                                                             zpk: str, exact: float) -> None:
    # The issue's controllers: a lightly damped pair (γ = ‖h‖₁ = 127.325, once called "not
    # stable: keeps growing") and poles a factor 1000 apart (γ = 1, once no_counterexample).
    # A Hurwitz A is a proof of incremental stability, with the gain.
    spec = tmp_path / "linear.yaml"
    spec.write_text("nlverify: 1\nname: linear\n"
                    "plant: {class: L, P: {tf: {num: [1.0], den: [1.0, 1.0]}}, F: ['0']}\n"
                    f"controller:\n  zpk: {zpk}\nreference: {{step: 1.0}}\n")
    code, out, err = run_cli("incremental", str(spec), "--map", "controller", "--radius", "1",
                             "--radius", "10", "--delta", "1", "--json")
    assert code == 0, err
    result = next(c for c in json.loads(out)["checks"] if c["target"] == "controller")
    assert result["verdict"] == "proved"
    assert_bound(result["metrics"]["incremental_gain"], float(exact), 1000.0)
