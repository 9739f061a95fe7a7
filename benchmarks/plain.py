"""The bench campaign as a user writes it with scipy: ``solve_ivp`` per trajectory,
restarted at every controller sample with the controller output held.

The same loop as :mod:`handwritten` (the controller advanced by one RK4 step per 400 Hz
sample, in numpy), the plant by ``solve_ivp`` (RK45, rtol 1e-6, atol 1e-9) over each
sample period. Kept outside the package: it is the baseline the bench's headline ratio
is taken against.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.integrate
from handwritten import A1, A2, A3, B1, B2, B3

_CONTROL = np.array([
    [-A1, -A2, -A3, -1, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0, 0],
    [0, 1, 0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1, 0, 0, 0],
    [B1, B2, B3, 0, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0, -A1, -A2, -A3],
    [0, 0, 0, 0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 0, 0, 0, 1, 0]])
_INPUT = np.array([1.0, 0, 0, 0, 0, 0, 0, 0, 0])   # r = 1
_MEASURED = np.array([0, 0, 0, 0, 0, 0, -1.0, 0, 0])


def _plant(t: float, x: np.ndarray, u: float) -> list[float]:
    return [x[1] - x[0] ** 2, x[2], u]


def trajectory(theta_hat: float, horizon: float = 20.0, rate: float = 400.0,
               rtol: float = 1e-6, atol: float = 1e-9) -> np.ndarray:
    """The final state (x1, x2, x3, controller states) of one trajectory."""
    period = 1.0 / rate
    x, xc = np.zeros(3), np.zeros(9)

    def f(xc: np.ndarray, y: float) -> np.ndarray:
        return _CONTROL @ xc + _INPUT + _MEASURED * y

    for k in range(max(1, math.ceil(horizon * rate - 1e-9))):
        y = x[0]
        u = (2 * theta_hat * xc[3] * xc[5] + 2 * theta_hat * xc[4] ** 2 + B1 * xc[0]
             + B2 * xc[1] + B3 * xc[2] + B1 * xc[6] + B2 * xc[7] + B3 * xc[8])
        k1 = f(xc, y)
        k2 = f(xc + period / 2 * k1, y)
        k3 = f(xc + period / 2 * k2, y)
        k4 = f(xc + period * k3, y)
        xc = xc + period / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        sol = scipy.integrate.solve_ivp(_plant, (k * period, (k + 1) * period), x,
                                        args=(u,), rtol=rtol, atol=atol)
        x = sol.y[:, -1]
    return np.concatenate([x, xc])
