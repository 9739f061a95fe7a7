"""The data log and the signals ξ, η₁, η₂(λ) of the λ program, by stable filtering.

Sampled data are handled by continuous-time integration: every filter is applied with
scipy's ``lsim`` to the piecewise-linear interpolation of the samples, which lsim
integrates exactly (matrix exponential of the filter augmented with the input's slope).
Truncated L₂ norms of sampled signals use the trapezoidal rule on the samples.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from nlverify.errors import SpecError
from nlverify.youla.factors import CoprimeFactors
from nlverify.youla.transfer import Rational

COLUMNS = ("t", "u_hat", "y_hat", "u", "y")
"""The log's columns: t, the feedforward û and the ideal output ŷ, the controller's
output u and the measured output y."""

MAX_BYTES = 64 * 2**20
UNIFORM_TOLERANCE = 1e-6  # relative deviation of a sample interval from the first one


@dataclasses.dataclass(frozen=True, eq=False)
class DataLog:
    """Uniformly sampled signals t, û, ŷ, u, y of one experiment, starting at rest."""

    t: np.ndarray
    u_hat: np.ndarray
    y_hat: np.ndarray
    u: np.ndarray
    y: np.ndarray
    source: str  # "simulation" or the CSV file


def read_csv(path: Path, shown: str) -> DataLog:
    """Read a log with the header ``t, u_hat, y_hat, u, y`` (any order; û and ŷ may be
    written ``û``/``ŷ``).

    Raises
    ------
    SpecError
        Located in the CSV file (``shown:LINE:COL: column: message``) for a missing or
        unknown column, a value that is not a finite number, a ragged row, fewer than
        three samples, or times that are not increasing and uniformly spaced.
    """
    aliases = {"û": "u_hat", "ŷ": "y_hat", "uhat": "u_hat", "yhat": "y_hat"}
    # A device or a pipe never ends or blocks: only regular files of bounded size.
    if not path.is_file():
        raise SpecError("no such data log (or not a regular file)", file=shown)
    if path.stat().st_size > MAX_BYTES:
        raise SpecError(f"the data log has {path.stat().st_size} bytes; at most {MAX_BYTES}",
                        file=shown)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read the data log: {exc}", file=shown) from None

    def fail(message: str, line: int | None = None, col: int | None = None, field: str = "",
             hint: str = "") -> SpecError:
        return SpecError(message, file=shown, line=line, col=col, field=field, hint=hint)

    if not rows:
        raise fail("the data log is empty", hint="write a header t,u_hat,y_hat,u,y")
    header = [aliases.get(h.strip(), h.strip()) for h in rows[0]]
    for j, name in enumerate(header):
        if name not in COLUMNS:
            raise fail(f"unknown column '{rows[0][j].strip()}'", 1, j + 1,
                       hint=f"the columns are {', '.join(COLUMNS)}")
        if header.index(name) != j:
            raise fail(f"column '{name}' appears twice", 1, j + 1)
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise fail(f"missing column(s) {', '.join(missing)}", 1, 1,
                   hint=f"the header must name {', '.join(COLUMNS)}")
    values = np.empty((len(rows) - 1, len(COLUMNS)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise fail(f"{len(row)} values in a row of {len(header)} columns", i + 2, 1)
        for j, text in enumerate(row):
            try:
                number = float(text)
            except ValueError:
                number = math.nan
            if not math.isfinite(number):
                raise fail(f"expected a finite number, got '{text.strip()}'", i + 2, j + 1,
                           field=header[j])
            values[i, COLUMNS.index(header[j])] = number
    if len(values) < 3:
        raise fail(f"{len(values)} samples; the program needs at least 3")
    t = values[:, 0]
    step = np.diff(t)
    first = step[0]
    bad = np.flatnonzero(~(np.abs(step - first) <= UNIFORM_TOLERANCE * abs(first)) |
                         (step <= 0))
    if bad.size:
        raise fail(f"the times are not increasing and uniformly spaced (interval "
                   f"{step[bad[0]]:g} after {first:g})", int(bad[0]) + 3,
                   header.index("t") + 1, field="t",
                   hint="resample the log on a uniform grid")
    return DataLog(values[:, 0], values[:, 1], values[:, 2], values[:, 3], values[:, 4],
                   source=shown)


def filtered(g: Rational, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The response of G from rest to the piecewise-linear interpolation of x(t)."""
    if not np.any(x):
        return np.zeros_like(x)
    if g.den.size == 1:
        return g.num[-1] * x
    import scipy.signal

    _, y, _ = scipy.signal.lsim((g.num, g.den), x, t - t[0], interp=True)
    return np.asarray(y, dtype=float).reshape(-1)


@dataclasses.dataclass(frozen=True, eq=False)
class ProgramSignals:
    """The signals of the program on the log's samples, affine in λ where they depend on it.

    η₂(λ) = ``eta2_0`` + ``eta2_basis`` λ and the predicted tracking error
    D_c ξ = ``track_0`` − ``track_basis`` λ (columns: one per basis element).
    """

    t: np.ndarray
    xi: np.ndarray
    eta1: np.ndarray
    eta2_0: np.ndarray
    eta2_basis: np.ndarray
    track_0: np.ndarray
    track_basis: np.ndarray


def program_signals(factors: CoprimeFactors, basis: Sequence[Rational], log: DataLog
                    ) -> ProgramSignals:
    """ξ = U(u − û) + V(ŷ − y), η₁ = V ŷ − U û − ξ, η₂(λ) = N ŷ + D û + Σ λᵢ Q_ci ξ and
    D_c ξ = D ξ − Σ λᵢ U Q_ci ξ, each by filtering the log."""
    f = factors
    t = log.t
    xi = filtered(f.U, t, log.u - log.u_hat) + filtered(f.V, t, log.y_hat - log.y)
    eta1 = filtered(f.V, t, log.y_hat) - filtered(f.U, t, log.u_hat) - xi
    eta2_0 = filtered(f.N, t, log.y_hat) + filtered(f.D, t, log.u_hat)
    eta2_basis = np.column_stack([filtered(q, t, xi) for q in basis])
    track_0 = filtered(f.D, t, xi)
    track_basis = np.column_stack([filtered(f.U * q, t, xi) for q in basis])
    return ProgramSignals(t, xi, eta1, eta2_0, eta2_basis, track_0, track_basis)


def trapezoid_weights(t: np.ndarray, end: float) -> np.ndarray:
    """Weights w with Σ wⱼ x(tⱼ)² the trapezoidal ∫ x² over the samples with tⱼ ≤ end."""
    k = int(np.searchsorted(t, end + 1e-9 * max(1.0, abs(end)), side="right"))
    w = np.zeros_like(t)
    if k >= 2:
        h = np.diff(t[:k])
        w[:k - 1] += h / 2
        w[1:k] += h / 2
    return w


def truncated_norm(x: np.ndarray, weights: np.ndarray) -> float:
    """‖x‖ on [t₀, end] from trapezoid weights."""
    return float(np.sqrt(np.sum(weights * x * x)))
