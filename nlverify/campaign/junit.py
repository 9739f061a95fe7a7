"""JUnit XML of a campaign, in the Ant/JUnit layout Jenkins and GitLab read.

One ``<testsuite>`` per spec (in campaign order), one ``<testcase>`` per spec × scenario.
A case whose expectations do not all hold carries a ``<failure>`` with the verdicts, the
expectation that failed and the commands that reproduce it; a unit that raised, an
``<error>``. Every suite has the attributes and children the Ant schema requires
(``properties``, ``system-out``, ``system-err``; ``timestamp`` without a time zone).
"""

from __future__ import annotations

import datetime as dt
import shlex
import socket
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from nlverify.campaign.judge import CaseOutcome
from nlverify.verdicts import Verdict


def replay_commands(outcome: CaseOutcome, db: str) -> list[str]:
    """The commands that reproduce a case: each unit's check with its overrides, options
    and seed, and the replay of every stored counterexample (a falsified montecarlo
    result's run)."""
    commands = [unit.reproduce for unit in outcome.case.units]
    for run_id, result in zip(outcome.result_runs, outcome.results, strict=True):
        if result.check == "montecarlo" and result.verdict is Verdict.FALSIFIED:
            commands.append(f"nlverify replay {run_id} --db {shlex.quote(db)}")
    return list(dict.fromkeys(commands))


def junit_tree(name: str, outcomes: Sequence[CaseOutcome], *, db: str, started: str,
               seconds: float) -> ET.ElementTree:
    """The JUnit document of a campaign's case outcomes."""
    root = ET.Element("testsuites", name=name, tests=str(len(outcomes)),
                      failures=str(sum(o.status == "failed" for o in outcomes)),
                      errors=str(sum(o.status == "error" for o in outcomes)),
                      time=f"{seconds:.3f}")
    suites: dict[str, list[CaseOutcome]] = {}
    for o in outcomes:
        suites.setdefault(o.case.spec_name, []).append(o)
    stamp = dt.datetime.fromisoformat(started).astimezone(dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    host = socket.gethostname() or "localhost"
    for number, (spec, cases) in enumerate(suites.items()):
        suite = ET.SubElement(
            root, "testsuite", name=spec, package=name, id=str(number), timestamp=stamp,
            hostname=host, tests=str(len(cases)),
            failures=str(sum(o.status == "failed" for o in cases)),
            errors=str(sum(o.status == "error" for o in cases)), skipped="0",
            time=f"{sum(o.seconds for o in cases):.3f}")
        properties = ET.SubElement(suite, "properties")
        for key, value in (("spec_file", cases[0].case.spec_file),
                           ("spec_hash", cases[0].case.spec_hash), ("database", db)):
            ET.SubElement(properties, "property", name=key, value=value)
        lines = []
        for o in cases:
            testcase = ET.SubElement(suite, "testcase", name=o.case.id,
                                     classname=f"{name}.{spec}", time=f"{o.seconds:.3f}")
            lines.append(f"{o.case.id}: {o.status}")
            lines += [f"  {r.check}:{r.target}: {r.verdict}: {r.summary}" for r in o.results]
            if o.status == "passed":
                continue
            body = "\n".join(o.problems() + [""] + [f"{r.check}:{r.target}: {r.verdict}: "
                                                    f"{r.summary}" for r in o.results]
                             + ["", "reproduce:"] + [f"  {c}" for c in replay_commands(o, db)])
            if o.status == "error":
                element = ET.SubElement(testcase, "error", type="unit error",
                                        message=o.errors[0])
            else:
                element = ET.SubElement(testcase, "failure", type="expectation",
                                        message="; ".join(o.problems()))
            element.text = body
        ET.SubElement(suite, "system-out").text = "\n".join(lines)
        ET.SubElement(suite, "system-err").text = ""
    ET.indent(root)
    return ET.ElementTree(root)


def write_junit(path: str, tree: ET.ElementTree) -> None:
    """Write the document (UTF-8, with the XML declaration), replacing the file at once."""
    target = Path(path)
    partial = target.with_name(target.name + ".partial")
    tree.write(partial, encoding="utf-8", xml_declaration=True)
    partial.replace(target)
