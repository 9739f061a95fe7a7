"""An installed nlverify (a wheel, not the editable checkout) lists and checks its catalog.

The wheel is built from a copy of the project (so the checkout gets no build folders),
installed without dependencies into a fresh venv that sees the environment's packages
(the base interpreter's, and, when the tests run inside a virtualenv, that virtualenv's),
and run from an unrelated folder with no PYTHONPATH: the catalog must come from the
installed package data.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT, SPECS


def _run(*args: str | Path, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=900, check=False)


def see_the_outer_venv(python: Path, env: dict[str, str]) -> None:
    """Let the venv of ``python`` see the packages of the virtualenv these tests run in.

    ``--system-site-packages`` shows the base interpreter's packages only; inside a
    virtualenv (sys.prefix != sys.base_prefix) the dependencies live in its site-packages,
    which a .pth file in the new venv's site-packages puts on sys.path after the new venv's
    own (so the wheel installed there comes first). Outside one this does nothing.
    """
    if sys.prefix == sys.base_prefix:
        return
    purelib = _run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])",
                   cwd=python.parent, env=env)
    assert purelib.returncode == 0, purelib.stderr
    outer = [p for p in site.getsitepackages() if Path(p).is_dir()]
    (Path(purelib.stdout.strip()) / "outer-venv.pth").write_text("\n".join(outer) + "\n")


@pytest.mark.slow
def test_wheel_ships_the_catalog_and_checks_a_spec_from_any_folder(tmp_path: Path) -> None:
    source = tmp_path / "source"
    source.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    for name in ("nlverify", "specs"):
        shutil.copytree(ROOT / name, source / name, symlinks=True, ignore=ignore)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NLVERIFY_DB")}
    env["NLVERIFY_DB"] = str(tmp_path / "results.db")
    dist = tmp_path / "dist"
    built = _run(sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", dist, source,
                 cwd=tmp_path, env=env)
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = dist.glob("nlverify-*.whl")
    venv = tmp_path / "venv"
    made = _run(sys.executable, "-m", "venv", "--system-site-packages", venv, cwd=tmp_path,
                env=env)
    assert made.returncode == 0, made.stderr
    python, nlverify = venv / "bin" / "python", venv / "bin" / "nlverify"
    see_the_outer_venv(python, env)
    installed = _run(python, "-m", "pip", "install", "--no-deps", "--no-index", wheel,
                     cwd=tmp_path, env=env)
    assert installed.returncode == 0, installed.stderr[-3000:]

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run(python, "-c", "import nlverify; print(nlverify.__file__)", cwd=elsewhere,
                 env=env)
    package = Path(where.stdout.strip()).parent
    assert package.is_relative_to(venv), where.stdout  # the wheel, not the checkout

    listed = _run(nlverify, "specs", "--json", cwd=elsewhere, env=env)
    assert listed.returncode == 0, listed.stderr
    entries = json.loads(listed.stdout)
    assert sorted(Path(e["file"]).name for e in entries) == sorted(
        p.name for p in SPECS.glob("*.yaml"))
    for entry in entries:
        path = Path(entry["path"])
        assert path.is_file() and path.is_relative_to(package), entry
        assert entry["title"], entry

    example11 = next(e["path"] for e in entries if e["name"] == "example11")
    checked = _run(nlverify, "check", example11, "--json", cwd=elsewhere, env=env)
    # exit 0: the spec's expect: verdicts (incremental and montecarlo falsified) hold
    assert checked.returncode == 0, (checked.stdout[-2000:], checked.stderr[-2000:])
    verdicts = {c["check"]: c["verdict"] for c in json.loads(checked.stdout)["checks"]
                if c["target"] in ("F", "loop")}
    assert verdicts.get("montecarlo") == "falsified" and verdicts.get("incremental") == \
        "falsified", verdicts
    assert (tmp_path / "results.db").is_file() and not list(elsewhere.iterdir())
