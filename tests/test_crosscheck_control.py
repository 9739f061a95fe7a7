"""A seeded randomized cross-check of the LTI machinery against python-control: the
realizations of tf and zpk operators (frequency responses), the closed loop S(P, C) (its
poles) and the exact stability verdict, over systems of orders 1-5."""

from __future__ import annotations

import control
import numpy as np

from nlverify.model.lti import feedback_matrix, realize
from nlverify.model.stability import stability
from nlverify.spec.models import LTI

SYSTEMS = 250


def random_poles(rng: np.random.Generator, n: int) -> list[complex]:
    poles: list[complex] = []
    while len(poles) < n:
        re = rng.uniform(-3, 1) * 10 ** rng.uniform(-1, 1)
        if n - len(poles) >= 2 and rng.random() < 0.5:
            im = 10 ** rng.uniform(-1, 1)
            poles += [complex(re, im), complex(re, -im)]
        else:
            poles.append(complex(re))
    return poles


def response(m, s: complex) -> np.ndarray:
    return m.C @ np.linalg.solve(s * np.eye(m.n_states) - m.A, m.B) + m.D


def test_realizations_and_loops_agree_with_python_control() -> None:
    rng = np.random.default_rng(1216)
    decided = 0
    for _ in range(SYSTEMS):
        n_p, n_c = int(rng.integers(1, 6)), int(rng.integers(0, 4))
        zeros = [complex(z) for z in rng.normal(size=int(rng.integers(0, n_p)))]
        poles, gain = random_poles(rng, n_p), float(rng.uniform(0.2, 5))
        items = [[p.real, p.imag] if p.imag > 0 else p.real for p in poles if p.imag >= 0]
        P = realize(LTI.model_validate({"zpk": {"zeros": [z.real for z in zeros],
                                                "poles": items, "gain": gain}}), "P")
        den_c = np.real(np.poly(random_poles(rng, n_c))) if n_c else np.ones(1)
        num_c = rng.normal(size=n_c + 1) * 3
        C = realize(LTI.model_validate({"tf": {"num": num_c.tolist(),
                                               "den": den_c.tolist()}}), "C")
        P_ref = control.zpk(zeros, poles, gain)
        C_ref = control.tf(num_c, den_c)
        for s in (0.3j, 1.7j, 0.5 + 4j):
            np.testing.assert_allclose(response(P, s)[0, 0], P_ref(s), rtol=1e-8)
            np.testing.assert_allclose(response(C, s)[0, 0], C_ref(s), rtol=1e-8)
        loop = feedback_matrix(P, C)
        expected = control.feedback(P_ref * C_ref, 1).poles()
        verdict = stability(loop)
        # compare characteristic polynomials (pole sets are ill-conditioned for clusters)
        np.testing.assert_allclose(np.poly(verdict.poles), np.real(np.poly(expected)),
                                   rtol=1e-6, atol=1e-8 * np.max(np.abs(np.poly(expected))))
        abscissa = float(np.max(expected.real))
        if abs(abscissa) > 1e-6 * max(1.0, float(np.max(np.abs(expected)))):
            assert verdict.stable == (abscissa < 0)
            decided += 1
    assert decided > SYSTEMS * 0.9
