"""The bench campaign's loop written by hand as one numba kernel: the engine's yardstick.

The Appendix A model follower (plant x1' = x2 - x1², x2' = x3, x3' = u; the model
follower's nine controller states, θ̂ per trajectory) with the controller advanced by
one RK4 step per 400 Hz sample and the plant by ``substeps`` RK4 steps per sample, the
controller output held. Each trajectory folds the same metrics as the engine: sups of
the states, y, u and of the error r - y after the transient, the final error and state,
and the escape time beyond the threshold. Kept outside the package on purpose: it is
what a person who knows numba writes for this one model, and the bench compares the
generated kernel of :mod:`nlverify.sim.specialized` with it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

A1, A2, A3 = 9.5219, 35.3333, 66.6297     # denominator of C (s³ + A1 s² + A2 s + A3)
B1, B2, B3 = 70.2223, 40.0553, 10.0       # numerator of C


@numba.njit(inline="always")
def _controller(xc: np.ndarray, y: float, out: np.ndarray) -> None:  # pragma: no cover
    """The model follower's controller: C on r - y_m, the model, C_P on y_m - ŷ."""
    out[0] = -A1 * xc[0] - A2 * xc[1] - A3 * xc[2] - xc[3] + 1.0
    out[1] = xc[0]
    out[2] = xc[1]
    out[3] = xc[4]
    out[4] = xc[5]
    out[5] = B1 * xc[0] + B2 * xc[1] + B3 * xc[2]
    out[6] = -A1 * xc[6] - A2 * xc[7] - A3 * xc[8] + xc[3] - y
    out[7] = xc[6]
    out[8] = xc[7]


@numba.njit(inline="always")
def _output(xc: np.ndarray, theta_hat: float) -> float:  # pragma: no cover
    return (2.0 * theta_hat * xc[3] * xc[5] + 2.0 * theta_hat * xc[4] ** 2
            + B1 * xc[0] + B2 * xc[1] + B3 * xc[2] + B1 * xc[6] + B2 * xc[7] + B3 * xc[8])


@numba.njit(inline="always")
def _one(k: int, theta_hat: np.ndarray, samples: int, substeps: int, period: float,
         transient: float, threshold: float, final_state: np.ndarray, sup_y: np.ndarray,
         sup_u: np.ndarray, sup_error: np.ndarray, final_error: np.ndarray,
         escape: np.ndarray) -> None:  # pragma: no cover - compiled
    h = period / substeps
    x1 = x2 = x3 = 0.0
    xc = np.zeros(9)
    xt = np.empty(9)
    k1, k2, k3, k4 = np.empty(9), np.empty(9), np.empty(9), np.empty(9)
    sy = su = serr = 0.0
    err = 1.0
    for sample in range(samples):
        y = x1
        u = _output(xc, theta_hat[k])
        su = max(su, abs(u))
        _controller(xc, y, k1)
        for i in range(9):
            xt[i] = xc[i] + 0.5 * period * k1[i]
        _controller(xt, y, k2)
        for i in range(9):
            xt[i] = xc[i] + 0.5 * period * k2[i]
        _controller(xt, y, k3)
        for i in range(9):
            xt[i] = xc[i] + period * k3[i]
        _controller(xt, y, k4)
        for i in range(9):
            xc[i] += period / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        for j in range(substeps):
            a1, a2, a3 = x2 - x1 * x1, x3, u
            y1 = x1 + 0.5 * h * a1
            b1, b2, b3 = x2 + 0.5 * h * a2 - y1 * y1, x3 + 0.5 * h * a3, u
            y1 = x1 + 0.5 * h * b1
            c1, c2, c3 = x2 + 0.5 * h * b2 - y1 * y1, x3 + 0.5 * h * b3, u
            y1 = x1 + h * c1
            d1, d2 = x2 + h * c2 - y1 * y1, x3 + h * c3
            x1 += h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            x2 += h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            x3 += h * u
            if not (abs(x1) <= threshold and abs(x2) <= threshold and abs(x3) <= threshold):
                escape[k] = (sample * substeps + j + 1) * h
                return
            sy = max(sy, abs(x1))
            err = 1.0 - x1
            if (sample * substeps + j + 1) * h >= transient - 1e-12:
                serr = max(serr, abs(err))
    final_state[k, 0], final_state[k, 1], final_state[k, 2] = x1, x2, x3
    final_state[k, 3:] = xc
    sup_y[k], sup_u[k], sup_error[k], final_error[k] = sy, su, serr, err


@numba.njit(nogil=True)
def serial(theta_hat: np.ndarray, samples: int, substeps: int, period: float,
           transient: float, threshold: float, final_state: np.ndarray, sup_y: np.ndarray,
           sup_u: np.ndarray, sup_error: np.ndarray, final_error: np.ndarray,
           escape: np.ndarray) -> None:  # pragma: no cover - compiled
    """The trajectories one after the other on one thread."""
    for k in range(theta_hat.shape[0]):
        _one(k, theta_hat, samples, substeps, period, transient, threshold, final_state,
             sup_y, sup_u, sup_error, final_error, escape)


@numba.njit(nogil=True, parallel=True)
def parallel(theta_hat: np.ndarray, samples: int, substeps: int, period: float,
             transient: float, threshold: float, final_state: np.ndarray, sup_y: np.ndarray,
             sup_u: np.ndarray, sup_error: np.ndarray, final_error: np.ndarray,
             escape: np.ndarray) -> None:  # pragma: no cover - compiled
    """The trajectories split over numba's threads."""
    for k in numba.prange(theta_hat.shape[0]):
        _one(k, theta_hat, samples, substeps, period, transient, threshold, final_state,
             sup_y, sup_u, sup_error, final_error, escape)


def run(theta_hat: np.ndarray, horizon: float = 20.0, rate: float = 400.0,
        substeps: int = 10, threshold: float = 1e6, threads: bool = True
        ) -> dict[str, np.ndarray]:
    """Integrate one trajectory per θ̂; returns the metrics as arrays."""
    n = len(theta_hat)
    out = {"final_state": np.zeros((n, 12)), "sup_y": np.zeros(n), "sup_u": np.zeros(n),
           "sup_error": np.zeros(n), "final_error": np.full(n, np.nan),
           "escape": np.full(n, np.nan)}
    samples = max(1, math.ceil(horizon * rate - 1e-9))
    kernel = parallel if threads else serial
    kernel(np.ascontiguousarray(theta_hat, dtype=float), samples, substeps, 1.0 / rate,
           horizon / 2, threshold, out["final_state"], out["sup_y"], out["sup_u"],
           out["sup_error"], out["final_error"], out["escape"])
    return out
