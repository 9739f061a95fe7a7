"""Headless Chromium for the report tests: load a page, return its DOM and console lines."""

from __future__ import annotations

import dataclasses
import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")


def _find() -> str | None:
    return next((p for p in map(shutil.which, NAMES) if p), None)


def chromium() -> str:
    """The browser's path, installing Debian's ``chromium`` with apt when it is missing
    (as .ci/run does); skips the test, saying why, only when that is impossible."""
    found = _find()
    if found:
        return found
    apt = shutil.which("apt-get")
    if apt is None:
        pytest.skip("no Chromium on PATH and no apt-get to install it: browser test skipped")
    prefix = [] if os.geteuid() == 0 else ["sudo", "-n"]
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for step in (["update", "-qq"], ["install", "-y", "-qq", "chromium"]):
        done = subprocess.run([*prefix, apt, *step], env=env, capture_output=True, text=True,
                              check=False)
        if done.returncode != 0:
            pytest.skip(f"Chromium could not be installed (apt-get {step[0]}: "
                        f"{done.stderr.strip()[-200:]}): browser test skipped")
    found = _find()
    if not found:
        pytest.skip("apt-get installed chromium but no browser is on PATH: skipped")
    return found


@dataclasses.dataclass(frozen=True)
class Loaded:
    dom: str  # the document after the browser parsed it
    console: list[str]  # every console message (CSP violations, errors, logs)


def _flags(folder: Path) -> list[str]:
    """Headless, no network reach beyond the file, a profile in ``folder``, 1280 px wide."""
    return ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
            "--disable-extensions", f"--user-data-dir={folder / 'chromium-profile'}",
            "--window-size=1280,2400"]


def load(page: Path, screenshot: Path) -> Loaded:
    """Open ``page`` in headless Chromium with no network; save a screenshot."""
    browser = chromium()
    flags = [*_flags(screenshot.parent), "--enable-logging=stderr", "--v=0"]
    url = page.resolve().as_uri()
    dump = subprocess.run([browser, *flags, "--dump-dom", url], capture_output=True,
                          text=True, timeout=120, check=True)
    shot = subprocess.run([browser, *flags, f"--screenshot={screenshot}", url],
                          capture_output=True, text=True, timeout=120, check=True)
    console = [line for out in (dump.stderr, shot.stderr) for line in out.splitlines()
               if ":CONSOLE" in line]
    return Loaded(dump.stdout, console)


def measure(page: Path, script: str, folder: Path) -> object:
    """The JSON value of the JavaScript expression ``script`` evaluated in ``page`` after
    layout at 1280 px. The report's policy forbids scripts, so a copy of the page without
    that one meta element gets the script, which writes its value into the DOM."""
    text = re.sub(r'<meta http-equiv="Content-Security-Policy"[^>]*>', "",
                  page.read_text(encoding="utf-8"), count=1)
    probe = (f"<script>document.body.setAttribute('data-measured', "
             f"JSON.stringify(({script})));</script>")
    copy = folder / f"measured-{page.name}"
    copy.write_text(text.replace("</body>", probe + "</body>"), encoding="utf-8")
    dump = subprocess.run([chromium(), *_flags(folder), "--dump-dom", copy.resolve().as_uri()],
                          capture_output=True, text=True, timeout=120, check=True)
    found = re.search(r'data-measured="([^"]*)"', dump.stdout)
    assert found, dump.stdout[-2000:]
    return json.loads(html.unescape(found.group(1)))
