"""One way to call Clarabel through cvxpy, and the statuses the certificates act on."""

from __future__ import annotations

import warnings
from typing import Any

from nlverify.errors import is_solver_panic

OPTIMAL = "optimal"


def solve(problem: Any) -> str:
    """Solve with Clarabel; the cvxpy status (``optimal``, ``infeasible``,
    ``optimal_inaccurate``, ...), or ``solver_error`` when Clarabel fails (its error, or
    an internal panic: no certificate, never a crash)."""
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            # cvxpy warns of an inaccurate solution; the status says so already
            warnings.simplefilter("ignore")
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return "solver_error"
    except BaseException as exc:
        if not is_solver_panic(exc):
            raise
        return "solver_error"
    return str(problem.status)
