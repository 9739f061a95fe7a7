"""Headless Chromium for the report tests: load a page, return its DOM and console lines."""

from __future__ import annotations

import dataclasses
import os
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


def load(page: Path, screenshot: Path) -> Loaded:
    """Open ``page`` in headless Chromium with no network; save a screenshot."""
    browser = chromium()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
             "--v=0", "--no-first-run", "--disable-extensions",
             f"--user-data-dir={screenshot.parent / 'chromium-profile'}",
             "--window-size=1280,2400"]
    url = page.resolve().as_uri()
    dump = subprocess.run([browser, *flags, "--dump-dom", url], capture_output=True,
                          text=True, timeout=120, check=True)
    shot = subprocess.run([browser, *flags, f"--screenshot={screenshot}", url],
                          capture_output=True, text=True, timeout=120, check=True)
    console = [line for out in (dump.stderr, shot.stderr) for line in out.splitlines()
               if ":CONSOLE" in line]
    return Loaded(dump.stdout, console)
