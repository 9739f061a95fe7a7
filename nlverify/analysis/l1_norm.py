"""An upper bound on ‖h‖₁ = ∫₀^∞ |c e^{At} b| dt for Hurwitz A, with no cap on time scales.

The method (docs/l1-gain.md):

- Coordinates in which every block of A contracts in the Euclidean norm: the real modal
  form (1x1 and normal 2x2 blocks [[σ, ω], [−ω, σ]]) when the eigenvectors are well
  conditioned, else the Cholesky factor of a shifted Lyapunov solution
  (A + αI)ᵀP + P(A + αI) = −I, so that ‖e^{As}‖ ≤ e^{−αs} in each block.
- With g(t) = c A⁻¹ e^{At} b (g' = h, g(∞) = 0), ‖h‖₁ is the total variation of g: the
  sum of |g(z_{k+1}) − g(z_k)| over the sign changes z_k of h. The time axis is walked in
  steps Δ on which h is certified to have no zero (|h(a)| > Δ sup|h'|) or to be monotone
  (|h'(a)| > Δ sup|h''|, one zero at most, located); sup|h⁽ᵐ⁾| over [a, ∞) is bounded by
  Σ_k ‖c_k‖ ‖A_k^m x_k(a)‖, which shrinks as fast modes die out, so steps grow with them.
- The walk ends when every block but the slowest is below 1e-12 of the total: the
  slowest block's own ∫|h_k| is summed in closed form (a geometric series over the
  half-periods of a damped sinusoid), the others by their bound ‖c_k‖ ‖x_k‖ / α_k.
- Every error term (zero location, rounding of the walk, of the similarity and of the
  sums) is added, so the result is ≥ the exact value.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = float(np.finfo(float).eps)
_TAIL = 1e-12         # the walk stops when the neglected blocks are below this of the total
_MAX_STEPS = 200_000  # steps of the walk (sign changes cost a few each); beyond: None
_MODAL_CONDITION = 1e7  # eigenvector condition number up to which the modal form is used


class _Coordinates:
    """A similarity x̂ = S⁻¹x after which each block of Â contracts at rate α_k."""

    def __init__(self, A: np.ndarray, S: np.ndarray, blocks: list[tuple[int, int]],
                 alpha: np.ndarray, modal: bool) -> None:
        self.A = A  # Â = S⁻¹ A S
        self.S = S
        self.blocks = blocks
        self.starts = np.array([lo for lo, _ in blocks])
        self.alpha = alpha
        self.modal = modal
        self.condition = float(np.linalg.cond(S))

    def norms(self, v: np.ndarray) -> np.ndarray:
        """Euclidean norm of each block of v."""
        return np.sqrt(np.add.reduceat(v * v, self.starts))


def _modal(A: np.ndarray) -> _Coordinates | None:
    import scipy.linalg

    w, V = np.linalg.eig(A)
    if not np.isfinite(np.linalg.cond(V)) or np.linalg.cond(V) > _MODAL_CONDITION:
        return None
    order = np.lexsort((w.imag, w.real))  # conjugates adjacent, as cdf2rdf needs
    w, V = w[order], V[:, order]
    try:
        wr, Vr = scipy.linalg.cdf2rdf(w, V)
    except ValueError:
        return None
    if np.linalg.cond(Vr) > _MODAL_CONDITION:
        return None
    blocks: list[tuple[int, int]] = []
    i, n = 0, len(w)
    while i < n:
        size = 2 if i + 1 < n and wr[i, i + 1] != 0.0 else 1
        blocks.append((i, i + size))
        i += size
    alpha = np.array([-wr[lo, lo] for lo, _ in blocks])
    if np.any(alpha <= 0):
        return None
    return _Coordinates(wr, Vr, blocks, alpha, modal=True)


def _lyapunov(A: np.ndarray) -> _Coordinates | None:
    import scipy.linalg

    n = A.shape[0]
    decay = -float(np.max(np.linalg.eigvals(A).real))
    for fraction in (0.5, 0.25, 0.1):
        shifted = A + fraction * decay * np.eye(n)
        P = scipy.linalg.solve_continuous_lyapunov(shifted.T, -np.eye(n))
        try:
            L = np.linalg.cholesky((P + P.T) / 2)
        except np.linalg.LinAlgError:
            continue
        S = np.linalg.inv(L.T)  # x̂ = Lᵀx, so ‖x̂‖ = ‖x‖_P
        Ahat = L.T @ A @ S
        # ‖e^{Âs}‖ ≤ e^{−αs} with α = −λ_max((Â + Âᵀ)/2), checked on the computed Â
        mu = float(np.max(np.linalg.eigvalsh((Ahat + Ahat.T) / 2)))
        alpha = -mu - 4 * n * _EPS * float(np.linalg.norm(Ahat, 2))
        if alpha > 0:
            return _Coordinates(Ahat, S, [(0, n)], np.array([alpha]), modal=False)
    return None


def coordinates(A: np.ndarray) -> _Coordinates | None:
    """Contracting block coordinates of a Hurwitz A (None when none could be verified)."""
    return _modal(A) or _lyapunov(A)


def _block_tail(c: np.ndarray, x: np.ndarray, A: np.ndarray) -> float:
    """∫₀^∞ |c e^{As} x| ds in closed form for a 1x1 block or a block [[σ, ω], [−ω, σ]]."""
    d = -float(A[0, 0])
    if len(x) == 1:
        return abs(float(c[0] * x[0])) / d
    omega = float(A[0, 1])
    # c e^{As} x = e^{−ds} (p cos ωs + q sin ωs) = R e^{−ds} sin(ωs + φ)
    p = float(c @ x)
    q = float(c[0] * x[1] - c[1] * x[0])
    R = math.hypot(p, q)
    if R == 0.0:
        return 0.0
    if omega < 0:
        omega, q = -omega, -q
    phi = math.atan2(p, q) % math.pi
    s1 = (math.pi - phi) / omega  # the first zero
    k = d * d + omega * omega
    partial = (math.exp(-d * s1) * omega + d * math.sin(phi) + omega * math.cos(phi)) / k
    decay = -math.expm1(-d * math.pi / omega)  # 1 − q, q = e^{−dπ/ω}
    halves = math.exp(-d * s1) * omega * (2.0 - decay) / (k * decay)
    return R * (partial + halves)


def l1_norm(A: np.ndarray, b: np.ndarray, c: np.ndarray,
            coords: _Coordinates | None = None) -> float | None:
    """An upper bound on ∫₀^∞ |c e^{At} b| dt, tight to about 1e-9 relative.

    None when A is not Hurwitz (or no contracting coordinates could be verified, or the
    walk needs more than 200,000 steps: about 10,000 sign changes before the slowest block
    dominates).

    Example
    -------
    >>> l1_norm(np.array([[-2.0]]), np.array([3.0]), np.array([1.0])) >= 1.5
    True
    """
    import scipy.linalg

    coords = coords if coords is not None else coordinates(A)
    if coords is None:
        return None
    Ah = coords.A
    n = Ah.shape[0]
    x = np.linalg.solve(coords.S, b)
    ch = c @ coords.S
    cn = coords.norms(ch)
    scale = float(np.sum(cn * coords.norms(x) / coords.alpha))  # ≥ ‖h‖₁ (block bound)
    if scale == 0.0:
        return 0.0
    # The similarity's rounding moves h by about eps κ(S) of the block bound.
    error = 16.0 * n * _EPS * coords.condition * scale
    if coords.modal:  # blocks that carry nothing measurable: their whole bound is error
        negligible = cn * coords.norms(x) / coords.alpha <= 1e-14 * scale
        error += float(np.sum((cn * coords.norms(x) / coords.alpha)[negligible]))
        cn = np.where(negligible, 0.0, cn)
    q = np.linalg.solve(Ah.T, ch)  # g(x) = q·x
    qn = float(np.linalg.norm(q))
    A1, A2 = Ah, Ah @ Ah
    anorm = float(np.linalg.norm(Ah, 2))
    floor = 2.0 ** math.floor(math.log2(1e-6 / anorm))
    steps: dict[int, np.ndarray] = {}
    slowest = float(np.min(coords.alpha))
    total, drift = 0.0, 0.0
    g_prev = float(q @ x)
    for count in range(_MAX_STEPS):
        xn = coords.norms(x)
        tails = cn * (xn + drift) / coords.alpha
        slow = int(np.argmax(tails))
        rest = float(np.sum(tails) - tails[slow])
        if coords.modal and rest <= _TAIL * tails[slow]:
            lo, hi = coords.blocks[slow]
            closed = _block_tail(ch[lo:hi], x[lo:hi], Ah[lo:hi, lo:hi])
            if rest <= _TAIL * (total + closed):
                error += rest + cn[slow] * drift / coords.alpha[slow] + 8 * _EPS * closed
                return _outward(total + closed + error, count)
        elif not coords.modal and float(np.sum(tails)) <= _TAIL * total:
            return _outward(total + float(np.sum(tails)) + error, count)
        ax, a2x = A1 @ x, A2 @ x
        y0, y1, y2 = float(ch @ x), float(ch @ ax), float(ch @ a2x)
        err0 = float(np.linalg.norm(ch)) * drift + 4 * n * _EPS * float(cn @ xn)
        err1 = err0 * anorm
        K1 = float(cn @ coords.norms(ax)) + err1
        K2 = float(cn @ coords.norms(a2x)) + err1 * anorm
        reach = max((abs(y0) - err0) / K1 if K1 > 0 else math.inf,
                    (abs(y1) - err1) / K2 if K2 > 0 else math.inf)
        delta = floor if reach < 2 * floor else 2.0 ** math.floor(math.log2(reach / 2))
        j = round(math.log2(delta))
        if j not in steps:
            steps[j] = scipy.linalg.expm(Ah * delta)
        E = steps[j]
        x_next = E @ x
        # rounding errors of x contract with it (‖E‖ ≤ e^{−α Δ}), new ones are added
        drift = drift * math.exp(-slowest * delta) + 4 * (n + 1) * _EPS * float(
            np.linalg.norm(x))
        g_next = float(q @ x_next)
        h_next = float(ch @ x_next)
        if abs(y0) - err0 > K1 * delta:  # no zero in [a, a + Δ]: g is monotone there
            total += abs(g_next - g_prev)
        elif abs(y1) - err1 > K2 * delta:  # h monotone: at most one zero
            slope = abs(y1) - err1 - K2 * delta  # ≤ |h'| on the interval
            if y0 * h_next < 0:
                s = _zero(y0, y1, y2, delta)
                xz = scipy.linalg.expm(Ah * s) @ x
                gz, hz = float(q @ xz), float(ch @ xz)
                total += abs(gz - g_prev) + abs(g_next - gz)
                error += 2 * hz * hz / slope + qn * drift
            else:
                total += abs(g_next - g_prev)
            # a zero within the rounding of h(a + Δ) may sit on either side of it
            error += 2 * err0 * err0 / slope
        else:  # not certified at the smallest step: bound ∫|h| on it directly
            total += delta * (abs(y0) + err0) + K1 * delta * delta / 2
        error += 2 * qn * drift
        x, g_prev = x_next, g_next
    return None


def _zero(y0: float, y1: float, y2: float, delta: float) -> float:
    """A point near the zero of h on [0, Δ] from its Taylor terms (Newton on a quadratic)."""
    s = -y0 / y1
    for _ in range(3):
        s -= (y0 + y1 * s + y2 * s * s / 2) / (y1 + y2 * s)
    return min(max(s, 0.0), delta)


def _outward(value: float, terms: int) -> float:
    """Round a sum of ``terms`` nonnegative terms up past its floating-point error."""
    return float(np.nextafter(value * (1.0 + 2 * (terms + 16) * _EPS), math.inf))
