"""SISO rational transfer functions as numerator/denominator polynomials (highest power
of s first), with the algebra the Youla factors need."""

from __future__ import annotations

import dataclasses

import numpy as np

from nlverify.model.lti import StateSpaceMatrices


def _trim(p: np.ndarray) -> np.ndarray:
    p = np.trim_zeros(np.atleast_1d(np.asarray(p, dtype=float)), "f")
    return p if p.size else np.zeros(1)


@dataclasses.dataclass(frozen=True, eq=False)
class Rational:
    """G(s) = num(s) / den(s); the denominator is scaled monic."""

    num: np.ndarray
    den: np.ndarray

    def __post_init__(self) -> None:
        num, den = _trim(self.num), _trim(self.den)
        if not np.any(den):
            raise ValueError("zero denominator")
        object.__setattr__(self, "num", num / den[0])
        object.__setattr__(self, "den", den / den[0])

    @classmethod
    def constant(cls, value: float) -> Rational:
        return cls(np.array([value]), np.array([1.0]))

    @classmethod
    def from_state_space(cls, m: StateSpaceMatrices) -> Rational:
        """The transfer function of a SISO realization (scipy ``ss2tf``)."""
        if m.n_states == 0:
            return cls.constant(float(m.D[0, 0]))
        import scipy.signal

        num, den = scipy.signal.ss2tf(m.A, m.B, m.C, m.D)
        return cls(num[0], den)

    def __mul__(self, other: Rational) -> Rational:
        return Rational(np.polymul(self.num, other.num), np.polymul(self.den, other.den))

    def __add__(self, other: Rational) -> Rational:
        return Rational(np.polyadd(np.polymul(self.num, other.den),
                                   np.polymul(other.num, self.den)),
                        np.polymul(self.den, other.den))

    def scaled(self, factor: float) -> Rational:
        return Rational(self.num * factor, self.den)

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    @property
    def proper(self) -> bool:
        return self.num.size <= self.den.size

    def stable(self, margin: float = 0.0) -> bool:
        """Every pole in Re s < -margin (a constant is stable)."""
        poles = self.poles
        return bool(np.all(poles.real < -margin)) if poles.size else True

    def __call__(self, s: complex | np.ndarray) -> np.ndarray:
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A controllable-canonical realization (A, B, C, D) (scipy ``tf2ss``)."""
        if self.den.size == 1:
            return (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                    np.array([[self.num[-1]]]))
        import scipy.signal

        A, B, C, D = scipy.signal.tf2ss(self.num, self.den)
        return np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C), np.atleast_2d(D)

    def to_json(self) -> dict[str, list[float]]:
        return {"num": [float(c) for c in self.num], "den": [float(c) for c in self.den]}
