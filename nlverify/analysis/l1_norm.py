"""An upper bound on ‖h‖₁ = ∫₀^∞ |c e^{At} b| dt for Hurwitz A, with no cap on time scales.

The method (docs/linear-loops.md):

- Coordinates in which every block of A contracts in the Euclidean norm: the real modal
  form (1x1 and normal 2x2 blocks [[σ, ω], [−ω, σ]]) when the eigenvectors are well
  conditioned, else the Cholesky factor of a shifted Lyapunov solution
  (A + αI)ᵀP + P(A + αI) = −I, so that ‖e^{As}‖ ≤ e^{−αs} in each block.
- With g(t) = c A⁻¹ e^{At} b (g' = h, g(∞) = 0), ‖h‖₁ is the total variation of g: the
  sum of |g(z_{k+1}) − g(z_k)| over the sign changes z_k of h. The time axis is walked in
  steps Δ on which h is certified to have no zero or to be monotone (one zero at most,
  located), from its Taylor terms at a to order 3 and a bound on the fourth derivative:
  sup|h⁽⁴⁾| over [a, ∞) ≤ Σ_k ‖c_k‖ ‖A_k⁴ x_k(a)‖, which shrinks as fast modes die out, so
  steps grow with them.
- The walk ends when the bound ‖c_k‖ ‖x_k‖ / α_k on what is left of every block sums to
  below 1e-12 of the total, or when that holds for every block but one (in modal form):
  that block's own ∫|h_k| is then summed in closed form (a geometric series over the
  half-periods of a damped sinusoid), so a lightly damped pair is not walked to its end.
- Every error term (zero location, rounding of the walk, of the similarity and of the
  sums) is added, so the result is ≥ the exact value.
"""

from __future__ import annotations

import math

import numpy as np

_EPS = float(np.finfo(float).eps)
_TAIL = 1e-12         # the walk stops when the neglected blocks are below this of the total
_MAX_STEPS = 200_000  # steps of the walk (sign changes cost a few each); beyond: None
_ORDER = 4  # Taylor terms of h per step; the remainder is bounded through ‖Â⁴x‖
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
        self.size = 0.0  # ‖A‖ as the eigen-decomposition saw it (balanced)

    def propagate(self, s: float, x: np.ndarray) -> np.ndarray:
        """e^{Âs} x: in closed form per block of the modal form, else scipy's expm."""
        if not self.modal:
            import scipy.linalg

            return scipy.linalg.expm(self.A * s) @ x
        out = np.empty_like(x)
        for lo, hi in self.blocks:
            decay = math.exp(self.A[lo, lo] * s)
            if hi - lo == 1:
                out[lo] = decay * x[lo]
            else:
                c, sn = math.cos(self.A[lo, lo + 1] * s), math.sin(self.A[lo, lo + 1] * s)
                out[lo] = decay * (c * x[lo] + sn * x[lo + 1])
                out[lo + 1] = decay * (c * x[lo + 1] - sn * x[lo])
        return out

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
    """Contracting block coordinates of a Hurwitz A (None when none could be verified).

    A is balanced first (an exact diagonal similarity by powers of 2): the eigenvalues of a
    companion matrix with poles near −1e-9 ± 1e-6j are otherwise off by 1e-5 relative.
    """
    import scipy.linalg

    balanced, T = scipy.linalg.matrix_balance(A, permute=False)
    coords = _modal(balanced) or _lyapunov(balanced)
    if coords is None:
        return None
    coords.S = T @ coords.S  # T is exact (powers of 2): κ(S) stays that of the rest
    coords.size = float(np.linalg.norm(balanced, 2))
    return coords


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
    # The similarity's rounding moves A by about eps κ(S) ‖A‖, which moves each pole as
    # much and ‖h‖₁ (∝ 1/α for a slow pole) by that over α of the block bound.
    error = 16.0 * n * _EPS * coords.condition * scale * (
        1.0 + coords.size / float(np.min(coords.alpha)))
    if coords.modal:  # blocks that carry nothing measurable: their whole bound is error
        negligible = cn * coords.norms(x) / coords.alpha <= 1e-14 * scale
        error += float(np.sum((cn * coords.norms(x) / coords.alpha)[negligible]))
        cn = np.where(negligible, 0.0, cn)
    q = np.linalg.solve(Ah.T, ch)  # g(x) = q·x
    qn = float(np.linalg.norm(q))
    anorm = float(np.linalg.norm(Ah, 2))
    floor = 2.0 ** math.floor(math.log2(1e-6 / anorm))
    first = 2.0 ** math.ceil(math.log2(1.0 / anorm))
    steps: dict[int, np.ndarray] = {}
    slowest = float(np.min(coords.alpha))
    # Â^j for j ≤ 4 stacked, so one product gives x, Âx, ..., Â⁴x (rows of ``powers``)
    stack = np.vstack([np.linalg.matrix_power(Ah, j) for j in range(_ORDER + 1)])
    cnorm = float(np.linalg.norm(ch))
    grow = anorm ** np.arange(_ORDER + 1)
    total, drift, delta = 0.0, 0.0, 0.0
    g_prev = float(q @ x)
    for count in range(_MAX_STEPS):
        powers = (stack @ x).reshape(_ORDER + 1, n)
        bn = np.sqrt(np.add.reduceat(powers * powers, coords.starts, axis=1)) @ cn
        tails = cn * (np.sqrt(np.add.reduceat(x * x, coords.starts)) + drift) / coords.alpha
        left = float(np.sum(tails))
        if left <= _TAIL * total:  # everything left is negligible
            return _outward(total + left + error, count)
        slow = int(np.argmax(tails))
        rest = left - float(tails[slow])
        if coords.modal and rest <= _TAIL * tails[slow]:  # one block left: closed form
            lo, hi = coords.blocks[slow]
            closed = _block_tail(ch[lo:hi], x[lo:hi], Ah[lo:hi, lo:hi])
            if rest <= _TAIL * (total + closed):
                error += rest + cn[slow] * drift / coords.alpha[slow] + 8 * _EPS * closed
                return _outward(total + closed + error, count)
        # Taylor terms y_j = h^(j)(a), j < 4, and K >= sup |h^(4)| over [a, ∞)
        y = (powers[:_ORDER] @ ch).tolist()
        err = (cnorm * drift * grow + 4 * n * _EPS * bn).tolist()
        K = float(bn[_ORDER]) + err[_ORDER]
        delta = 2 * delta if delta else first
        while delta > floor and _lower(y, err, K, delta, 0) <= 0 and \
                _lower(y, err, K, delta, 1) <= 0:
            delta /= 2
        j = round(math.log2(delta))
        if j not in steps:
            steps[j] = coords.propagate(delta, np.eye(n)) if coords.modal else \
                scipy.linalg.expm(Ah * delta)
        x_next = steps[j] @ x
        # rounding errors of x contract with it (‖E‖ ≤ e^{−α Δ}), new ones are added
        drift = drift * math.exp(-slowest * delta) + 4 * (n + 1) * _EPS * float(
            np.linalg.norm(x))
        g_next = float(q @ x_next)
        h_next = float(ch @ x_next)
        if _lower(y, err, K, delta, 0) > 0:  # no zero in [a, a + Δ]: g is monotone there
            total += abs(g_next - g_prev)
        elif (slope := _lower(y, err, K, delta, 1)) > 0:  # h monotone: one zero at most
            if y[0] * h_next < 0:
                s = _zero(y, delta)
                for _ in range(3):  # Newton on the exact h: the cubic is a start
                    xz = coords.propagate(s, x)
                    s = min(max(s - float(ch @ xz) / float(ch @ (Ah @ xz)), 0.0), delta)
                xz = coords.propagate(s, x)
                gz, hz = float(q @ xz), float(ch @ xz)
                total += abs(gz - g_prev) + abs(g_next - gz)
                error += 2 * hz * hz / slope + qn * drift
            else:
                total += abs(g_next - g_prev)
            # a zero within the rounding of h(a + Δ) may sit on either side of it
            error += 2 * err[0] * err[0] / slope
        else:  # not certified at the smallest step: ∫|h| <= Δ sup|h| on it
            total += delta * _upper(y, err, K, delta)
        error += 2 * qn * drift
        x, g_prev = x_next, g_next
    return None


def peak_bound(A: np.ndarray, x: np.ndarray, c: np.ndarray,
               coords: _Coordinates | None = None) -> float | None:
    """An upper bound on sup_{t ≥ 0} |c e^{At} x| for Hurwitz A (a free response's peak).

    In the coordinates of :func:`coordinates` every block contracts, ‖e^{Â_k t}‖ ≤ 1, so
    |c e^{At} x| ≤ Σ_k ‖(cS)_k‖ ‖(S⁻¹x)_k‖; the rounding of the similarity (about
    eps κ(S) of it) is added. None when A is not Hurwitz (no contracting coordinates).

    Example
    -------
    >>> peak_bound(np.array([[-2.0]]), np.array([3.0]), np.array([1.0])) >= 3.0
    True
    """
    coords = coords if coords is not None else coordinates(A)
    if coords is None:
        return None
    n = coords.A.shape[0]
    value = float(np.sum(coords.norms(c @ coords.S)
                         * coords.norms(np.linalg.solve(coords.S, x))))
    return _outward(value * (1.0 + 16.0 * n * _EPS * coords.condition), n)


def _lower(y: list[float], err: list[float], K: float, delta: float, m: int) -> float:
    """A lower bound of |h^(m)| on [a, a + Δ] from the Taylor terms at a and the bound K on
    the fourth derivative: |y_m| − Σ_{j>m} |y_j| Δ^{j−m}/(j−m)! − K Δ^{4−m}/(4−m)!."""
    value = abs(y[m]) - err[m]
    for j in range(m + 1, _ORDER):
        value -= (abs(y[j]) + err[j]) * delta ** (j - m) / math.factorial(j - m)
    return value - K * delta ** (_ORDER - m) / math.factorial(_ORDER - m)


def _upper(y: list[float], err: list[float], K: float, delta: float) -> float:
    """An upper bound of |h| on [a, a + Δ], as :func:`_lower` with the signs turned."""
    value = sum((abs(y[j]) + err[j]) * delta ** j / math.factorial(j) for j in range(_ORDER))
    return value + K * delta ** _ORDER / math.factorial(_ORDER)


def _zero(y: list[float], delta: float) -> float:
    """A point near the zero of h on [0, Δ] from its Taylor terms (Newton on the cubic)."""
    def p(s: float) -> float:
        return y[0] + y[1] * s + y[2] * s * s / 2 + y[3] * s ** 3 / 6

    def dp(s: float) -> float:
        return y[1] + y[2] * s + y[3] * s * s / 2

    s = min(max(-y[0] / y[1], 0.0), delta)
    for _ in range(4):
        s = min(max(s - p(s) / dp(s), 0.0), delta)
    return s


def _outward(value: float, terms: int) -> float:
    """Round a sum of ``terms`` nonnegative terms up past its floating-point error."""
    return float(np.nextafter(value * (1.0 + 2 * (terms + 16) * _EPS), math.inf))
