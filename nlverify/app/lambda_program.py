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

    @property
    def exit_code(self) -> int:
        return self.run.exit_code


def lambda_spec(path: str, *, db_path: str, command: str,
                overrides: Sequence[tuple[str, Value]] = (), store_results: bool = True,
                progress: Progress = no_progress, expect: bool = False) -> LambdaRun:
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
                     overrides=overrides, progress=progress, store_results=store_results,
                     expect=expect)
    evidence = next(r.evidence for r in run.results if r.target == "program")
    assert isinstance(evidence, LambdaProgramEvidence)
    return LambdaRun(run, evidence)
