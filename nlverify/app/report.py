"""`nlverify report RUN | --campaign ID | --index`: one self-contained HTML file.

The store keeps metrics, not traces: a run's Monte Carlo envelope is re-simulated from the
stored spec text, options, seed and worst case with the project's engine.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path

import pydantic

from nlverify.app.results import find_run, open_store
from nlverify.errors import NlverifyError, StoreError, UsageError
from nlverify.evidence import SearchEvidence
from nlverify.report import sections
from nlverify.report.page import Page, Section, render
from nlverify.store.db import StoredRun, now
from nlverify.verdicts import CheckResult

REPORTS = Path("reports")
ENVELOPES = 2  # searches re-simulated per report (a sweep has one per grid value)


@dataclasses.dataclass(frozen=True)
class Written:
    """A report written: where, about what, and how many plots it holds."""

    path: Path
    title: str
    plots: int

    def to_json(self) -> dict[str, object]:
        return {"path": str(self.path), "title": self.title, "plots": self.plots}


def run_file(run_id: str) -> str:
    """The file name of a run's report (in the reports folder)."""
    return f"run-{run_id}.html"


def _write(page: Page, out: Path) -> Written:
    if out.suffix.lower() not in (".html", ".htm"):
        raise UsageError(f"-o {out}: a report is an HTML file; name it *.html")
    if out.is_dir():
        raise UsageError(f"-o {out}: is a folder; give a file name such as {out / 'x.html'}")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(render(page), encoding="utf-8")
    except OSError as exc:
        raise StoreError(f"cannot write the report {out}: {exc.strerror}") from None
    return Written(out, page.title, sum(len(s.plots) for s in page.sections))


def _envelope_targets(results: list[CheckResult]) -> list[CheckResult]:
    """The searches worth a re-simulated envelope: the whole loop first, then failures."""
    searches = [r for r in results if isinstance(r.evidence, SearchEvidence)]
    searches.sort(key=lambda r: (r.target != "loop", r.verdict.passed))
    return searches[:ENVELOPES]


def _search_sections(run: StoredRun, results: list[CheckResult], text: str | None,
                     units: Mapping[str, str]) -> list[Section]:
    from nlverify.app.stored import stored_system
    from nlverify.report.envelope import envelope

    chosen = {id(r) for r in _envelope_targets(results)}
    out = []
    for result in results:
        ev = result.evidence
        if not isinstance(ev, SearchEvidence) or id(result) not in chosen:
            continue
        drawn, why = None, "the run's spec text is not stored"
        if text is not None:
            try:
                options, system = stored_system(run, text, ev)
                cases = ev.stored_cases()
                seed = run.seed if options.seed is None else options.seed
                drawn = envelope(system, options, seed, cases[0] if cases else None)
            except (NlverifyError, pydantic.ValidationError) as exc:
                # a run stored by another version may not rebuild: report the rest
                why = " ".join(str(exc).split())
        out.append(sections.search(result, drawn, None if drawn else why, units))
    return out


def _linear_section(run: StoredRun, text: str | None) -> Section:
    """The run's loop linearized at x* as `nlverify linear` does it, with its margins and
    Bode/Nyquist plot, or why there is none."""
    from nlverify.analysis.margins import loop_transfer
    from nlverify.app.linear import system_analysis
    from nlverify.app.linear_plot import loop_figure
    from nlverify.app.stored import run_system
    from nlverify.report.linear import linear, no_linear
    from nlverify.report.plots import to_svg

    if text is None:
        return no_linear("the run's spec text is not stored")
    try:
        analysis = system_analysis(run_system(run, text), run.spec_path)
    except (NlverifyError, pydantic.ValidationError) as exc:
        # a run stored by another version may not rebuild: report the rest
        return no_linear(" ".join(str(exc).split()).rstrip("."))
    parts, found = analysis.parts, analysis.figures
    if parts is None or found is None:
        return no_linear(analysis.reason)
    svg = to_svg(loop_figure(loop_transfer(parts), analysis.name))
    return linear(parts, found, analysis.equilibrium, svg)


def run_page(run: StoredRun, results: list[CheckResult], text: str | None) -> Page:
    """The report of one run, its sections chosen by what the run holds: the outcome
    first, then the evidence and its plots, the metadata and options last (collapsed)."""
    spec = None
    if text is not None:
        from nlverify.spec.load import load_spec_text

        spec = load_spec_text(text, f"<spec of run {run.id}>").spec
    units = spec.units if spec is not None else {}
    parts: list[Section | None] = [sections.outcome(run, results)]
    parts += _search_sections(run, results, text, units)
    parts += sections.sweeps(run.spec_name, results)
    parts += [sections.growth(results),
              sections.certificates(results, units), sections.lambda_program(results),
              sections.harmonics(results), _linear_section(run, text),
              sections.metrics(results), sections.overview(run),
              sections.options(run), sections.spec_text(text)]
    title = f"{run.spec_name}: {run.design_verdict}"
    subtitle = f"run {run.id}, {run.started[:19].replace('T', ' ')} UTC"
    if spec is not None and spec.title:
        subtitle = f"{spec.title} — {subtitle}"
    return Page(title, subtitle,
                [p for p in parts if p is not None], now())


def report_run(db_path: str, run_id: str, out: str | None = None) -> Written:
    """Write the report of one run (default ``reports/run-ID.html``)."""
    with open_store(db_path) as store:
        run = find_run(store, run_id, db_path)
        results = store.results(run.id)
        text = store.spec_text(run.spec_hash)
    page = run_page(run, results, text)
    return _write(page, Path(out) if out else REPORTS / run_file(run.id))


def campaign_file(campaign_id: str) -> str:
    """The file name of a campaign's report (in the reports folder)."""
    return f"campaign-{campaign_id}.html"


def _links(folder: Path) -> Callable[[StoredRun], str | None]:
    """Links to the run reports that exist beside the page being written."""
    def href(run: StoredRun) -> str | None:
        return run_file(run.id) if (folder / run_file(run.id)).is_file() else None
    return href


def _campaign_links(folder: Path) -> Callable[[str], str | None]:
    """Links to the campaign reports that exist beside the page being written."""
    def href(campaign_id: str) -> str | None:
        name = campaign_file(campaign_id)
        return name if (folder / name).is_file() else None
    return href


def report_campaign(db_path: str, campaign: str, out: str | None = None) -> Written:
    """Write a campaign's report (``campaign``: its id, a unique id prefix, or its name for
    the latest run of it): the spec × scenario matrix and its runs' sweeps."""
    from nlverify.store.campaigns import campaign_id_of, find_campaign

    with open_store(db_path) as store:
        campaign_id = campaign_id_of(store, campaign, "--campaign")
        runs = store.runs(campaign=campaign_id)
        if not runs:
            raise UsageError(f"no runs of campaign '{campaign_id}' in {db_path} "
                             "(`nlverify results list` shows the campaign ids)")
        results = {r.id: store.results(r.id) for r in runs}
        try:
            name = str(find_campaign(store, campaign_id, "--campaign")["name"])
        except UsageError:  # runs that carry the id without a campaign row
            name = campaign_id
    path = Path(out) if out else REPORTS / campaign_file(campaign_id)
    href = _links(path.parent)
    curves: dict[str, dict[str, sections.Curve]] = {}
    for run in runs:
        for parameter, curve in sections.sweep_points(results[run.id]).items():
            curves.setdefault(parameter, {})[run.spec_name] = curve
    parts = [sections.matrix(name, runs, href)]
    parts += [sections.sweep_section(parameter, found) for parameter, found in curves.items()]
    parts.append(sections.runs_index(runs, href))
    title = f"campaign {name}" + (f" ({campaign_id})" if name != campaign_id else "")
    page = Page(title, f"{len(runs)} runs of "
                f"{len({r.spec_name for r in runs})} specs", parts, now())
    return _write(page, path)


def report_index(db_path: str, out: str | None = None) -> Written:
    """Write the index of every stored run, linked to the run reports in the folder."""
    with open_store(db_path) as store:
        runs = store.runs()
    path = Path(out) if out else REPORTS / "index.html"
    href = _links(path.parent)
    linked = sum(href(r) is not None for r in runs)
    page = Page("nlverify results", f"{len(runs)} runs in {db_path}; {linked} with a "
                "report in this folder (`nlverify report RUN` writes one)",
                [sections.runs_index(runs, href, _campaign_links(path.parent))], now())
    return _write(page, path)


def write_report(db_path: str, run_id: str | None = None, campaign_id: str | None = None,
                 index: bool = False, out: str | None = None) -> Written:
    """Write the report of a run, of a campaign or the index: exactly one of them.

    Raises
    ------
    UsageError
        When not exactly one of ``run_id``, ``campaign_id`` and ``index`` is given.
    """
    if sum((run_id is not None, campaign_id is not None, index)) != 1:
        raise UsageError("give one of RUN, --campaign ID or --index")
    if run_id is not None:
        return report_run(db_path, run_id, out)
    if campaign_id is not None:
        return report_campaign(db_path, campaign_id, out)
    return report_index(db_path, out)
