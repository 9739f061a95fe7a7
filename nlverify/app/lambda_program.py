"""`nlverify lambda`: the λ program of a spec, run and stored like `check --only lambda`."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from nlverify.app.check import check_spec
from nlverify.errors import UsageError
from nlverify.evidence import LambdaProgramEvidence
from nlverify.pipeline import CheckRun
from nlverify.progress import Progress, no_progress
from nlverify.spec.load import load_spec_file
from nlverify.spec.overrides import Value


@dataclasses.dataclass(frozen=True)
class LambdaRun:
    """The stored check run and the program's typed evidence."""

    run: CheckRun
    evidence: LambdaProgramEvidence

    def to_json(self) -> dict[str, Any]:
        return {**self.run.to_json(), "lambda_program": self.evidence.to_json()}

    def iteration_rows(self) -> list[dict[str, str]]:
        """One row per iterate of the convex–concave procedure (the first is the start)."""
        return [{"#": str(k), "objective": f"{it.objective:.8g}", "solver status": it.status,
                 "kept": "yes" if it.accepted else "no",
                 "solve time (s)": f"{it.solve_time_s:.3f}",
                 "λ": ", ".join(f"{v:.5g}" for v in it.lam)}
                for k, it in enumerate(self.evidence.iterations)]

    def checkpoint_rows(self) -> list[dict[str, str]]:
        return [{"t": f"{c.t:g}", "‖η₁‖": f"{c.eta1_norm:.6g}",
                 "γ‖η₂(λ*)‖": f"{c.gamma_eta2_norm:.6g}",
                 "max over admissible λ": f"{c.reachable:.6g}",
                 "holds": "yes" if c.satisfied else "no"} for c in self.evidence.checkpoints]


def lambda_spec(path: str, *, db_path: str, command: str,
                overrides: Sequence[tuple[str, Value]] = (), store_results: bool = True,
                progress: Progress = no_progress) -> LambdaRun:
    """Run the spec's ``lambda`` check (options from its ``checks:``) and store the run.

    Raises
    ------
    UsageError
        When the spec has no ``lambda_program`` block.
    """
    if load_spec_file(path).spec.lambda_program is None:
        raise UsageError(f"{path}: the spec has no lambda_program block; add one to run "
                         "the λ program (see specs/README.md)")
    run = check_spec(path, db_path=db_path, command=command, only="lambda",
                     overrides=overrides, progress=progress, store_results=store_results)
    evidence = next(r.evidence for r in run.results if r.target == "program")
    assert isinstance(evidence, LambdaProgramEvidence)
    return LambdaRun(run, evidence)
