"""The Python API: what the commands do, as functions that return typed objects.

For notebooks and scripts::

    import nlverify
    run = nlverify.check("spec.yaml", set={"theta_hat": 1.5})
    run.design_verdict, run.metrics["montecarlo:loop"]
    run                      # in Jupyter: the run's report, inline

Each function calls the same application function as its command (:mod:`nlverify.app`),
with the same validation: bad input raises the command's exception
(:class:`~nlverify.errors.UserError` and its subclasses, with the same one-line message)
instead of exiting. Runs are stored in the database the CLI uses (``$NLVERIFY_DB``, else
``./nlverify.db``) unless ``db=`` names another or ``store=False``. Everything heavy is
imported inside the functions, so that ``import nlverify`` stays cheap.
"""

from __future__ import annotations

import dataclasses
import html
import json
import numbers
import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from nlverify.app.results import RunDetail
    from nlverify.app.simulate import SimulationRun
    from nlverify.evidence import Evidence
    from nlverify.pipeline import CheckRun
    from nlverify.progress import Progress
    from nlverify.sim.vectorized import Trace
    from nlverify.spec.overrides import Value
    from nlverify.store.db import StoredRun
    from nlverify.store.queries import QueryResult
    from nlverify.verdicts import CheckResult, Expectation

Sets = Mapping[str, "float | str"] | Sequence[str]
"""Overrides as ``{"theta_hat": 1.5, "u2.bound": 0.4}`` or as the CLI's ``"NAME=VALUE"``."""

Path = str | os.PathLike[str]  # a file, as text or a pathlib.Path

REPORT_HEIGHT_PX = 720  # of the frame a run's report is shown in, inline in Jupyter


def _overrides(sets: Sets | None) -> tuple[tuple[str, Value], ...]:
    """``set=`` as the pipeline's overrides, read as ``--set`` is (same checks, messages)."""
    from nlverify.spec.sets import parse_sets

    if sets is None:
        return ()
    if isinstance(sets, Mapping):
        # repr of a float is exact, so a number (numpy's too) arrives as the very float given
        items = [f"{name}={float(value)!r}" if isinstance(value, numbers.Real) and
                 not isinstance(value, bool) else f"{name}={value}"
                 for name, value in sets.items()]
        return parse_sets(items)
    return parse_sets([sets] if isinstance(sets, str) else list(sets))


def _db(db: Path | None) -> str:
    """The results database: ``db``, else the CLI's default (read when called)."""
    from nlverify.store.db import default_db_path

    return os.fspath(db) if db is not None else default_db_path()


def _call(name: str, spec: str, **given: Any) -> str:
    """The call as text, stored as the run's command (the CLI stores its command line)."""
    def default(v: Any) -> bool:  # left out, as an option not given is on the command line
        return v is None or v is False or (isinstance(v, tuple | list | dict) and not v)

    shown = ", ".join([repr(spec)] + [f"{k}={v!r}" for k, v in given.items() if not default(v)])
    return f"nlverify.{name}({shown})"


@dataclasses.dataclass(frozen=True)
class Run:
    """A run of :func:`check` or :func:`certify`: its results, evidence and metrics.

    ``check_run`` is what the command renders (:class:`nlverify.pipeline.CheckRun`);
    ``db`` the database the run was written to (None: not stored).
    """

    check_run: CheckRun
    db: str | None

    @property
    def results(self) -> list[CheckResult]:
        """Every check's result, in plan order (``check``, ``target``, ``verdict``,
        ``summary``, ``metrics``, ``evidence``)."""
        return self.check_run.results

    @property
    def evidence(self) -> dict[str, Evidence]:
        """Each result's typed evidence, by ``"check:target"``."""
        return {f"{r.check}:{r.target}": r.evidence for r in self.results}

    @property
    def metrics(self) -> dict[str, Mapping[str, Any]]:
        """Each result's metrics, by ``"check:target"``."""
        return {f"{r.check}:{r.target}": r.metrics for r in self.results}

    @property
    def design_verdict(self) -> str:
        """The checks' combined verdict, whatever was expected."""
        return self.check_run.design_verdict

    @property
    def outcome(self) -> str:
        """passed, failed or inconclusive: what the exit code says."""
        return self.check_run.outcome.word

    @property
    def exit_code(self) -> int:
        """The exit code the command would have ended with."""
        return self.check_run.exit_code

    @property
    def expectations(self) -> list[Expectation]:
        return self.check_run.expectations

    @property
    def skipped(self) -> tuple[tuple[str, str], ...]:
        """(check, why it does not apply) for every planned check that did not run."""
        return self.check_run.skipped

    @property
    def headline(self) -> str:
        """The command's last line (design verdict, expectations, exit code)."""
        return self.check_run.headline

    @property
    def run_id(self) -> str | None:
        """The stored run's id (None: not stored)."""
        return self.check_run.run_id

    def to_json(self, *, evidence: bool = False) -> dict[str, Any]:
        """What ``--json`` prints."""
        return self.check_run.to_json(evidence=evidence)

    def stored(self) -> StoredRun:
        """The run as the store holds it (what ``nlverify results show`` reads).

        Raises
        ------
        UsageError
            When the run was not stored.
        """
        from nlverify.app.results import find_run, open_store
        from nlverify.errors import UsageError

        if self.run_id is None or self.db is None:
            raise UsageError("this run was not stored (store=False)")
        with open_store(self.db) as store:
            return find_run(store, self.run_id, self.db)

    def report_html(self) -> str:
        """The run's report (what ``nlverify report RUN`` writes) as one HTML document."""
        from nlverify.app.report import run_page
        from nlverify.report.page import render

        if self.run_id is not None and self.db is not None:
            from nlverify.app.results import find_run, open_store

            with open_store(self.db) as store:
                run = find_run(store, self.run_id, self.db)
                results, text = store.results(run.id), store.spec_text(run.spec_hash)
            return render(run_page(run, results, text))
        from nlverify.store.db import RunRecord, now

        prepared, loaded = self.check_run.prepared, self.check_run.prepared.loaded
        moment = now()
        record = RunRecord.of(
            spec_hash=loaded.hash, spec_name=loaded.spec.name, spec_text=loaded.text,
            spec_path=loaded.file, command="(not stored)", started=moment, finished=moment,
            outcome=self.check_run.outcome, seed=loaded.spec.seed, results=self.results,
            expectations=self.expectations, overrides=dict(prepared.overrides),
            resolved=prepared.resolved)
        return render(run_page(record, self.results, loaded.text))

    def _repr_html_(self) -> str:
        # The report is a whole document with its own styles and security policy: framed,
        # so that neither leaks into the notebook.
        return (f'<iframe srcdoc="{html.escape(self.report_html(), quote=True)}" '
                f'style="width: 100%; height: {REPORT_HEIGHT_PX}px; border: 0"></iframe>')

    def __repr__(self) -> str:
        return f"<nlverify.Run {self.run_id or '(not stored)'}: {self.headline}>"


def check(spec: Path, *, set: Sets | None = None, only: str | None = None,  # noqa: A002
          options: Mapping[str, Any] | None = None, bisect: str | None = None,
          seed: int | None = None, expect: bool = False, db: Path | None = None,
          store: bool = True, progress: Progress | None = None) -> Run:
    """Run a spec's checks, judge its expectations and store the run (``nlverify check``).

    Parameters
    ----------
    spec
        The spec file.
    set
        Overrides, as ``--set``: ``{"theta_hat": 1.5, "u2.bound": 0.4}``.
    only, options, bisect
        ``--only CHECK``, its ``--option`` values (JSON data), ``--bisect CHANNEL``.
    seed
        The random seed, in place of the spec's.
    expect
        ``--expect``: judge the spec's expectations even when ``set`` changes the design.
    db, store
        The results database (default: the CLI's); ``store=False`` writes nothing.
    progress
        Called with (message, fraction done).

    Raises
    ------
    UserError
        For a bad spec or argument (the command's message); nothing is run or written.
    StoreError
        When the run cannot be written (``store=False`` does not write).

    Example
    -------
    >>> run = nlverify.check("specs/example11.yaml", only="structure")  # doctest: +SKIP
    >>> run.design_verdict  # doctest: +SKIP
    'proved'
    """
    from nlverify.app.check import bisect_only, check_spec, parse_options
    from nlverify.spec.options import merge_options

    spec = os.fspath(spec)
    only, only_options = bisect_only(only, bisect)
    # read as --option NAME=JSON is, with its checks and messages
    given = parse_options(only, [f"{k}={json.dumps(v)}" for k, v in (options or {}).items()])
    if given:
        only_options = merge_options(only_options or {}, given)
    path = _db(db)
    checked = check_spec(spec, db_path=path, only=only, overrides=_overrides(set),
                         store_results=store, only_options=only_options, progress=progress,
                         seed=seed, expect=expect,
                         command=_call("check", spec, set=set, only=only, options=options,
                                       bisect=bisect, seed=seed, expect=expect))
    return _stored(checked, path if store else None)


def certify(spec: Path, *, certificates: Sequence[str] = (), set: Sets | None = None,  # noqa: A002
            expect: bool = False, db: Path | None = None, store: bool = True,
            progress: Progress | None = None) -> Run:
    """Seek a spec's Lyapunov, LMI and SOS certificates, each re-verified exactly before it
    is called proved (``nlverify certify``); stored as :func:`check` stores.

    ``certificates`` names those to seek (default: the spec's, else those sought by
    default where they apply); the other arguments are :func:`check`'s.
    """
    from nlverify.app.certify import certify_spec
    from nlverify.certify.registry import CERTIFICATE_NAMES
    from nlverify.errors import UsageError
    from nlverify.progress import no_progress

    spec = os.fspath(spec)
    names = [certificates] if isinstance(certificates, str) else list(certificates)
    for name in names:
        if name not in CERTIFICATE_NAMES:  # what --certificate's choice refuses
            raise UsageError(f"certificate {name!r}: no such certificate (available: "
                             f"{', '.join(CERTIFICATE_NAMES)})")
    path = _db(db)
    checked = certify_spec(spec, certificates=names, overrides=_overrides(set), db_path=path,
                           store_results=store, progress=progress or no_progress,
                           expect=expect, command=_call("certify", spec, set=set,
                                                        certificates=tuple(names),
                                                        expect=expect))
    return _stored(checked, path if store else None)


def _stored(checked: CheckRun, db: str | None) -> Run:
    """The run, or the store's error when it could not be written."""
    if checked.store_error is not None:
        raise checked.store_error
    return Run(checked, db)


@dataclasses.dataclass(frozen=True)
class Simulation:
    """The trajectories of :func:`simulate`: arrays of times, states, outputs, inputs.

    ``traces[k]`` is trajectory k (``t`` (T,), ``x`` (T, n), ``y`` (T, p), ``u`` (T, m),
    the inputs as applied); a trajectory that diverged ends at its last step below the
    threshold, so lengths may differ. ``run`` is what the command renders.
    """

    run: SimulationRun

    @property
    def traces(self) -> list[Trace]:
        result = self.run.result
        return [result.traces[str(k)] for k in range(len(result))]

    @property
    def state_names(self) -> tuple[str, ...]:
        """The columns of ``x``: the loop's states."""
        return self.run.result.state_names

    @property
    def output_names(self) -> tuple[str, ...]:
        """The columns of ``y``."""
        return tuple(self.run.system.output_names)

    @property
    def input_names(self) -> tuple[str, ...]:
        """The columns of ``u``."""
        return tuple(s.name for s in self.run.system.u)

    @property
    def t(self) -> np.ndarray:
        """Trajectory 0's times (the one of a ``zero`` disturbance)."""
        return self.traces[0].t

    @property
    def x(self) -> np.ndarray:
        """Trajectory 0's loop states, (T, n)."""
        return self.traces[0].x

    @property
    def y(self) -> np.ndarray:
        """Trajectory 0's outputs, (T, p)."""
        return self.traces[0].y

    @property
    def u(self) -> np.ndarray:
        """Trajectory 0's applied inputs, (T, m)."""
        return self.traces[0].u

    @property
    def metrics(self) -> list[dict[str, Any]]:
        """Each trajectory's metrics (sup |x_i|, sup |r - y1|, divergence, ...)."""
        return [self.run.result.summary(k) for k in range(len(self.run.result))]

    @property
    def warnings(self) -> tuple[str, ...]:
        return self.run.warnings

    def to_json(self) -> dict[str, Any]:
        """What ``--json`` prints."""
        return self.run.to_json()


def simulate(spec: Path, *, disturbance: str = "zero", n: int | None = None, seed: int = 0,
             set: Sets | None = None, engine: str = "fast",  # noqa: A002
             horizon: float = 20.0, dt: float | None = None, plot: str | None = None,
             progress: Progress | None = None) -> Simulation:
    """Simulate closed-loop trajectories of a spec (``nlverify simulate``); nothing stored.

    ``disturbance`` is ``--disturbance``'s ``FAMILY[:k=v,...]`` (``"constant"``,
    ``"piecewise:hold=0.5,scale=0.8"``); ``engine`` one of ``fast``, ``reference``, ...
    (``nlverify simulate --help``); ``plot`` an SVG file to write.

    Example
    -------
    >>> sim = nlverify.simulate("specs/example11.yaml", horizon=5)  # doctest: +SKIP
    >>> sim.t.shape, sim.x.shape  # doctest: +SKIP
    ((5001,), (5001, 1))
    """
    from nlverify.app.simulate import check_plot, simulate_spec
    from nlverify.progress import no_progress
    from nlverify.sim.disturbances import parse_family

    spec = os.fspath(spec)
    family, family_options = parse_family(disturbance)
    check_plot(plot)
    return Simulation(simulate_spec(spec, family, family_options, n=n, seed=seed,
                                    overrides=_overrides(set), engine=engine, horizon=horizon,
                                    dt=dt, plot=plot, progress=progress or no_progress))


def results(*, spec: str | None = None, verdict: str | None = None, since: str | None = None,
            campaign: str | None = None, limit: int | None = None,
            db: Path | None = None) -> list[StoredRun]:
    """Stored runs, oldest first, filtered as ``nlverify results list`` filters.

    ``spec`` a spec's name; ``verdict`` a design verdict or outcome; ``since`` a date or an
    age (``"7d"``); ``campaign`` an id, id prefix or name; ``limit`` the newest N.
    """
    from nlverify.app.results import list_runs

    return list_runs(_db(db), spec=spec, verdict=verdict, since=since, campaign=campaign,
                     limit=limit)


def result(run_id: str, *, db: Path | None = None) -> RunDetail:
    """One stored run with its results, spec text and counterexamples
    (``nlverify results show``); ``run_id`` may be a unique prefix."""
    from nlverify.app.results import show_run

    return show_run(_db(db), run_id)


def query(sql: str, parameters: Sequence[Any] = (), *, db: Path | None = None) -> QueryResult:
    """One reading SQL statement on the results database (``nlverify query``): its
    ``columns`` and ``rows``; ``?`` placeholders take ``parameters``. A statement that would
    write raises :class:`~nlverify.errors.UsageError` (``nlverify results schema``
    describes the tables)."""
    from nlverify.store.queries import run_query

    return run_query(_db(db), sql, parameters)


__all__ = ["Run", "Simulation", "certify", "check", "query", "result", "results", "simulate"]
