"""The report's plots, each a matplotlib figure returned as inline SVG text.

Text is drawn as paths (``svg.fonttype = "path"``), so a report needs no font and no
network; element ids are salted per plot so that several SVGs can share one HTML page.
"""

from __future__ import annotations

import io
import itertools
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

_SALT = itertools.count()


def _figure(rows: int = 1, height: float = 3.2) -> tuple[Figure, list[Axes]]:
    from matplotlib.figure import Figure

    # Figure(), not pyplot: no global state, no GUI backend, nothing to close.
    fig = Figure(figsize=(7.5, height * rows), layout="constrained")
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig, axes


def to_svg(fig: Figure) -> str:
    """The figure as an ``<svg>`` element (no XML prolog), ready to inline in HTML."""
    import matplotlib

    out = io.StringIO()
    with matplotlib.rc_context({"svg.fonttype": "path",
                                "svg.hashsalt": f"nlverify-{next(_SALT)}"}):
        # no date in the metadata: a page differs from another only by what it shows
        fig.savefig(out, format="svg", metadata={"Date": None})
    text = out.getvalue()
    return text[text.index("<svg"):]


def _plain(name: str) -> str:
    """A label without matplotlib mathtext: '$' in a name is a dollar sign."""
    return name.replace("$", r"\$")


def label(name: str, units: Mapping[str, str], key: str | None = None) -> str:
    """An axis label: the name, and its unit in brackets where the spec declares one
    (``key``: the name the unit is declared under, e.g. ``time`` for ``t``)."""
    unit = units.get(key or name)
    return _plain(f"{name} [{unit}]" if unit else name)


def envelope(t: np.ndarray, samples: np.ndarray, output: str, *,
             nominal: np.ndarray | None, worst: tuple[np.ndarray, np.ndarray] | None,
             worst_label: str, disturbance: tuple[np.ndarray, np.ndarray] | None,
             channels: Sequence[str], percentiles: tuple[float, float] = (5.0, 95.0),
             units: Mapping[str, str] | None = None) -> str:
    """The Monte Carlo envelope of an output: the percentile band of ``samples`` (N, len t;
    NaN past an escape), the median, the nominal and the worst trace, and below it the
    disturbance (t, (len t, channels)) that drove the worst; ``units`` of the spec
    (``time`` and the output) on the axes."""
    units = units or {}
    fig, axes = _figure(2 if disturbance is not None else 1)
    ax = axes[0]
    lo, hi = percentiles
    with np.errstate(all="ignore"), warnings.catch_warnings():
        # 'All-NaN slice' at times when every trajectory has escaped: the band ends there.
        warnings.simplefilter("ignore", RuntimeWarning)
        band = np.nanpercentile(samples, [lo, 50.0, hi], axis=0)
    ax.fill_between(t, band[0], band[2], color="tab:blue", alpha=0.25,
                    label=f"{lo:g}-{hi:g} percentile of {len(samples)} trajectories")
    ax.plot(t, band[1], color="tab:blue", lw=1.0, label="median")
    if nominal is not None:
        ax.plot(t[: len(nominal)], nominal, color="black", lw=1.2, ls="--",
                label="nominal (no disturbance)")
    if worst is not None:
        ax.plot(worst[0], worst[1], color="tab:red", lw=1.4, label=_plain(worst_label))
    if worst is not None:
        _mark_escape(ax, worst, [band, nominal], output)
    ax.set_title(f"{_plain(output)}(t): Monte Carlo envelope", loc="left", fontsize=10)
    ax.set_ylabel(label(output, units))
    ax.legend(fontsize=7, loc="best")
    if disturbance is not None:
        tw, w = disturbance
        for i, name in enumerate(channels):
            axes[1].plot(tw, w[:, i], lw=1.0, label=_plain(name))
        axes[1].set_title("disturbance of the worst case", loc="left", fontsize=10)
        axes[1].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel(label("t", units, "time"))
    return to_svg(fig)


def _mark_escape(ax: Axes, worst: tuple[np.ndarray, np.ndarray],
                 kept: Sequence[np.ndarray | None], output: str) -> None:
    """A worst case that leaves the range of the ``kept`` curves by far would flatten them
    on a linear axis (and a symlog axis kinks them): the axis keeps their range, linear,
    and the point where the worst case leaves it is marked with how far it goes."""
    values = np.concatenate([np.ravel(k) for k in kept if k is not None])
    values = values[np.isfinite(values)]
    if not len(values):
        return
    lo, hi = float(values.min()), float(values.max())
    pad = 0.15 * max(hi - lo, 1e-6 * max(abs(lo), abs(hi)), 1e-12)
    lo, hi = lo - pad, hi + pad
    t, y = worst
    finite = np.isfinite(y)
    outside = np.flatnonzero(finite & ((y < lo) | (y > hi)))
    if not len(outside) or np.nanmax(np.abs(y)) <= 10 * max(abs(lo), abs(hi)):
        return  # it stays near the rest: the axis shows it whole
    ax.set_ylim(lo, hi)
    first = outside[0]
    edge = hi if y[first] > hi else lo
    peak = float(y[finite][np.argmax(np.abs(y[finite]))])
    ax.plot([t[first]], [edge], marker="^" if edge == hi else "v", ms=8, color="tab:red",
            clip_on=False, zorder=5)
    ax.annotate(f"worst case leaves the axes at t = {t[first]:.3g} "
                f"(reaches {_plain(output)} = {peak:.3g})", xy=(t[first], edge),
                xytext=(6, -12 if edge == hi else 6), textcoords="offset points",
                fontsize=7, color="tab:red")


def growth(radii: Sequence[float], deltas: Sequence[float],
           omega: Sequence[Sequence[float | None]], target: str) -> str:
    """ω(δ, R) against R on log-log axes, one line per δ (``omega[i][j]``: δ_i, R_j)."""
    fig, (ax,) = _figure()
    r = np.asarray(radii, dtype=float)
    for delta, row in zip(deltas, omega, strict=True):
        values = np.array([np.nan if v is None else float(v) for v in row])
        keep = np.isfinite(values) & (values > 0)
        ax.loglog(r[keep], values[keep], marker="o", ms=3, label=f"δ = {delta:g}")
    ax.set_xlabel("R (radius of u)")
    ax.set_ylabel("ω(δ, R)")
    ax.set_title(f"{_plain(target)}: growth of ω(δ, R)", loc="left", fontsize=10)
    ax.legend(fontsize=7)
    return to_svg(fig)


def level_set(P: np.ndarray, level: float, states: Sequence[str],
              region: Mapping[str, Sequence[float]], samples: np.ndarray,
              center: np.ndarray | None = None, units: Mapping[str, str] | None = None
              ) -> str:
    """The certified sublevel set (x - c)'P(x - c) <= level of one or two states, the
    region checked and the V-dot samples (rows (x..., V-dot)); one state: V-dot against x.
    The states' ``units`` of the spec on the axes."""
    c = np.zeros(len(states)) if center is None else np.asarray(center, dtype=float)
    fig, (ax,) = _figure(height=4.2 if len(states) == 2 else 3.2)
    P = np.atleast_2d(np.asarray(P, dtype=float))
    names = [label(s, units or {}) for s in states]
    if len(states) == 1:
        edge = float(np.sqrt(level / P[0, 0]))
        ax.axvspan(c[0] - edge, c[0] + edge, color="tab:green", alpha=0.2,
                   label=f"V <= {level:.4g}")
        if len(samples):
            ax.scatter(samples[:, 0], samples[:, 1], s=6, color="tab:blue", label="V̇ samples")
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_xlabel(names[0])
        ax.set_ylabel("V̇")
    else:
        # The ellipse x'Px = level from the eigendecomposition of P (symmetric, > 0).
        eigenvalues, vectors = np.linalg.eigh(P)
        angle = np.linspace(0.0, 2 * np.pi, 241)
        circle = np.vstack([np.cos(angle), np.sin(angle)])
        curve = vectors @ (np.sqrt(level / eigenvalues)[:, None] * circle)
        ax.plot(c[0] + curve[0], c[1] + curve[1], color="tab:green", lw=1.5,
                label=f"V = {level:.4g}")
        if len(samples):
            points = ax.scatter(samples[:, 0], samples[:, 1], c=samples[:, 2], s=6,
                                cmap="coolwarm", label="V̇ samples")
            fig.colorbar(points, ax=ax, label="V̇")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        ax.set_aspect("equal", adjustable="datalim")
    box = [region.get(s) for s in states]
    if all(b is not None for b in box):
        if len(states) == 1:
            ax.axvline(box[0][0], color="gray", ls=":")  # type: ignore[index]
            ax.axvline(box[0][1], color="gray", ls=":", label="region")  # type: ignore[index]
        else:
            (x0, x1), (y0, y1) = box  # type: ignore[misc]
            ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="gray", ls=":",
                    label="region")
    ax.set_title("Lyapunov certificate: level set and V̇ samples", loc="left", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    return to_svg(fig)


def iterations(series: Mapping[str, Sequence[float]], title: str) -> str:
    """Quantities per iteration (e.g. of the λ program: objective, margin), one line each."""
    fig, (ax,) = _figure()
    for name, values in series.items():
        ax.plot(np.arange(len(values)), values, marker="o", ms=3, label=_plain(name))
    ax.set_xlabel("iteration")
    ax.set_title(_plain(title), loc="left", fontsize=10)
    ax.legend(fontsize=7)
    return to_svg(fig)


def sweep(curves: Mapping[str, tuple[Sequence[float], Sequence[float], Sequence[bool]]],
          parameter: str, quantity: str, threshold: float) -> str:
    """One curve per design of ``quantity`` against the swept parameter, the ``threshold``
    above which a point fails; failing points marked with a cross (``curves[name] =
    (values, quantity, passed)``)."""
    fig, (ax,) = _figure()
    for name, (values, ys, passed) in curves.items():
        x = np.asarray(values, dtype=float)
        y = np.asarray(ys, dtype=float)
        ok = np.asarray(passed, dtype=bool)
        (line,) = ax.plot(x, y, lw=1.2, label=_plain(name))
        ax.scatter(x[ok], y[ok], s=14, color=line.get_color())
        ax.scatter(x[~ok], y[~ok], s=30, marker="x", color=line.get_color())
    every = np.concatenate([np.asarray(ys, dtype=float) for _, ys, _ in curves.values()])
    every = every[np.isfinite(every)]
    if len(every) and every.min() > 0 and every.max() > 100 * every.min():
        ax.set_yscale("log")  # margins over decades; a log axis has no kink, unlike symlog
    ax.axhline(threshold, color="tab:red", lw=0.8, ls=":", label=f"{threshold:g}: fails above")
    ax.set_xlabel(_plain(parameter))
    ax.set_ylabel(_plain(quantity))
    ax.set_title(f"sweep over {_plain(parameter)} (x: the point fails)", loc="left",
                 fontsize=10)
    ax.legend(fontsize=7)
    return to_svg(fig)



def spectrum(orders: Sequence[int], fundamental_hz: float,
             series: Mapping[str, Sequence[float]], title: str) -> str:
    """Bars at the harmonics k·f0 (dB axis), one bar per series (design, baseline) side
    by side at each harmonic."""
    fig, (ax,) = _figure()
    x = np.asarray(orders, dtype=float) * fundamental_hz
    width = 0.8 * fundamental_hz / max(1, len(series))
    values = np.concatenate([np.asarray(v, dtype=float) for v in series.values()])
    bottom = float(np.floor(values.min() / 10.0) * 10.0 - 10.0)  # bars rise from below
    for i, (name, dbs) in enumerate(series.items()):
        offset = (i - (len(series) - 1) / 2) * width
        heights = np.asarray(dbs, dtype=float) - bottom
        ax.bar(x + offset, heights, width=width, bottom=bottom, label=_plain(name))
    ax.set_xticks(x, [f"{v:g}" for v in x])
    ax.set_xlabel("frequency [Hz] (harmonics of the fundamental)")
    ax.set_ylabel("amplitude [dB]")
    ax.set_title(_plain(title), loc="left", fontsize=10)
    ax.legend(fontsize=7)
    return to_svg(fig)
