"""The Bode and Nyquist plots of a loop transfer L, by python-control, as one figure:
written as an SVG file by `nlverify linear --plot` and inlined in the HTML report."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def loop_figure(L: Any, title: str) -> Figure:
    """Bode magnitude and phase of L (left) and its Nyquist curve (right)."""
    import warnings

    import control
    from matplotlib.figure import Figure

    # Figure(), not pyplot: no global state, no GUI backend, nothing to close
    fig = Figure(figsize=(12, 6))
    grid = fig.add_gridspec(2, 2)
    bode = [[fig.add_subplot(grid[0, 0])], [fig.add_subplot(grid[1, 0])]]
    bode[1][0].sharex(bode[0][0])
    nyquist = fig.add_subplot(grid[:, 1])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's notes on its frequency ranges
        control.bode_plot(L, ax=bode, display_margins=True, title="")
        control.nyquist_plot(L, ax=nyquist, title="")
    # the Bode axes' title is python-control's line of margins
    nyquist.set_title("Nyquist: L(jω)", loc="left", fontsize=10)
    fig.suptitle(f"{title}: L = −K P, the loop linearized at x* and broken at the plant "
                 "input (Bode left, Nyquist right)", fontsize=11)
    fig.tight_layout()
    return fig


def plot_loop(L: Any, title: str, out: str) -> None:
    """The figure of :func:`loop_figure`, written as an SVG file."""
    loop_figure(L, title).savefig(out, format="svg")
