"""Proof, not hope: the whole rejection corpus goes through the CLI under a Python audit
hook, and no code of the spec is compiled or run, no process started, no socket opened;
the shipped specs are validated under the same hook.

An audit hook cannot be removed, so it is installed in a subprocess. The corpus is run
once before the hook is installed, so that every module the error paths import is loaded
and only what loading a spec does is watched. Every ``compile`` event must be the
expression parser's AST-only parse (filename ``PARSE_FILENAME``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from nlverify.expr.syntax import PARSE_FILENAME
from tests.conftest import ROOT

CORPUS = Path(__file__).resolve().parent / "golden" / "bad"

SCRIPT = r'''
import json, sys
from pathlib import Path

from nlverify.cli import main

corpus, db, out, shipped = Path(sys.argv[1]), sys.argv[2], sys.argv[3], Path(sys.argv[4])
files = sorted(corpus.glob("*.yaml"))
good = sorted(shipped.glob("*.yaml"))


def run(*args):
    try:
        main(list(args))
    except SystemExit as exc:
        return exc.code
    return 0


def run_corpus():
    codes = {f.name: [run("validate", str(f)), run("check", str(f), "--db", db, "--json")]
             for f in files}
    codes.update({"good:" + f.name: [run("validate", str(f))] for f in good})
    return codes


run_corpus()  # warm: imports everything the error paths need, before the hook
events = []
WATCHED = ("exec", "compile", "os.system", "os.posix_spawn", "os.fork", "os.forkpty",
           "subprocess.Popen", "pty.spawn", "ctypes.dlopen", "webbrowser.open")


def hook(event, args):
    if event in WATCHED or event.startswith(("socket.", "os.exec", "os.spawn")):
        if event == "compile":
            detail = args[1] if len(args) > 1 else None
        elif event == "exec":
            detail = getattr(args[0], "co_filename", repr(args[0]))
        else:
            detail = repr(args)[:200]
        events.append([event, str(detail)])


sys.addaudithook(hook)
codes = run_corpus()
sys.stdout.flush()
Path(out).write_text(json.dumps({"codes": codes, "events": events}))
'''


def test_the_rejection_corpus_runs_no_code_under_an_audit_hook(tmp_path: Path) -> None:
    out = tmp_path / "audit.json"
    db = tmp_path / "never.db"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "200"}
    env.pop("NLVERIFY_DEBUG", None)
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(CORPUS), str(db), str(out), str(ROOT / "specs")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(out.read_text())
    codes = report["codes"]
    bad = {k: v for k, v in codes.items() if not k.startswith("good:")}
    good = {k: v for k, v in codes.items() if k.startswith("good:")}
    assert len(bad) == len(list(CORPUS.glob("*.yaml"))) >= 70
    assert all(c == [2, 2] for c in bad.values()), bad
    # The shipped specs load under the same hook (validate builds the system too).
    assert good and all(c == [0] for c in good.values()), good
    assert not db.exists()
    events = [tuple(e) for e in report["events"]]
    others = [e for e in events if e[0] != "compile"]
    assert others == [], others[:10]
    compiles = [e for e in events if e[0] == "compile"]
    assert compiles, "the hook saw no expression parse: is it installed?"
    assert {filename for _, filename in compiles} == {PARSE_FILENAME}
