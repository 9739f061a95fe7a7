"""The Bode and Nyquist plots of a loop transfer L, by python-control, as one SVG."""

from __future__ import annotations

from typing import Any


def plot_loop(L: Any, title: str, out: str) -> None:
    """Bode magnitude and phase of L (left) and its Nyquist curve (right) in one SVG."""
    import warnings

    import control
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 6))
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
    fig.savefig(out, format="svg")
    plt.close(fig)
