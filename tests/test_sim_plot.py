"""`nlverify simulate --plot`: one panel per signal, every trajectory named in the legends,
disturbances drawn."""

from __future__ import annotations

import re
from pathlib import Path

from tests.conftest import SPECS, Cli


def test_plot_legend_names_every_trajectory_and_draws_the_disturbances(
        run_cli: Cli, tmp_path: Path) -> None:
    plot = tmp_path / "ex11.svg"
    code, _, err = run_cli("simulate", str(SPECS / "example11.yaml"), "--disturbance",
                           "sinusoid", "-n", "3", "--horizon", "2", "--plot", str(plot))
    assert code == 0, err
    # Text is drawn as paths; matplotlib keeps each text as an XML comment beside it.
    texts = set(re.findall(r"<!-- (.*?) -->", plot.read_text()))
    # one panel per signal, titled by what it is: signals of different scales never share
    assert {"output y", "input (applied) u", "disturbance (free channel) u1",
            "disturbance (free channel) u2", "state xp1"} <= texts, sorted(texts)
    assert plot.read_text().count('id="axes_') == 5
    for k in range(3):
        # Example 11's loop: output y, input u, free channels u1 and u2, one state xp1.
        for signal in ("y", "u", "u1", "u2"):
            assert f"{signal} #{k}" in texts, (signal, k, sorted(texts))
