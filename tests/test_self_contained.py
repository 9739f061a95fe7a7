"""The repository is self-contained: every document a file cites is in the repository.

Checked over every file git tracks: no mention of documents that live outside it (the
product brief, the shared folder); every ``*.md`` a file names exists, relative to the
repository root or to the citing file (a bare file name: anywhere in the repository);
every relative Markdown link resolves; and every ``docs/PAGE.md §N`` citation names a
section that page has.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from tests.conftest import ROOT

OUTSIDE = ("DESIGN.md", "../shared", "/work/shared", "STYLE.md")
MD_NAME = re.compile(r"(?<![\w./-])((?:\.\./|\./)?(?:[\w-]+/)*[\w-]+\.md)\b")
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
SECTION = re.compile(r"(docs/[\w-]+\.md) ((?:§[\d.]+(?:-§?[\d.]+)?(?:, )?)+)")


def tracked_text_files() -> list[Path]:
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                            check=True).stdout.decode().split("\0")
    files = []
    for name in filter(None, listed):
        path = ROOT / name
        if path.is_file() and not path.is_symlink():
            data = path.read_bytes()
            if b"\0" not in data:
                files.append(path)
    return files


FILES = tracked_text_files()


BASENAMES = {p.name for p in FILES}


def _exists(cited: str, citing: Path) -> bool:
    # a bare name (code building a path such as ROOT / "docs" / "evidence.md") counts when
    # some tracked file has it
    return ((ROOT / cited).exists() or (citing.parent / cited).exists()
            or ("/" not in cited and cited in BASENAMES))


def _sections(page: Path) -> set[str]:
    """The section numbers of a page: '## 10. ...' gives 10, '### 10.2 ...' gives 10.2."""
    headings = re.findall(r"^#{2,4} (\d+(?:\.\d+)*)\.? ", page.read_text(encoding="utf-8"),
                          re.M)
    return set(headings)


def test_the_checks_see_the_files() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in FILES}
    assert {"README.md", "specs/README.md", "docs/mathematics.md", "docs/catalog.md",
            "docs/verdicts.md", "nlverify/verdicts.py"} <= names


@pytest.mark.parametrize("path", FILES, ids=[p.relative_to(ROOT).as_posix() for p in FILES])
def test_no_file_cites_a_document_outside_the_repository(path: Path) -> None:
    if path == Path(__file__):
        return  # this file names them to look for them
    text = path.read_text(encoding="utf-8", errors="replace")
    for outside in OUTSIDE:
        assert outside not in text, f"{path.relative_to(ROOT)} cites {outside}"
    for cited in MD_NAME.findall(text):
        assert _exists(cited, path), f"{path.relative_to(ROOT)} cites {cited}, not in the repo"
    if path.suffix == ".md":
        for target in LINK.findall(text):
            if "://" not in target:
                assert _exists(target, path), f"{path.relative_to(ROOT)} links to {target}"
    for page, sections in SECTION.findall(text):
        have = _sections(ROOT / page)
        for number in re.findall(r"\d+(?:\.\d+)*", sections):
            assert number in have, f"{path.relative_to(ROOT)} cites {page} §{number}"


def test_a_missing_section_would_be_caught() -> None:
    # the section reader sees the numbered headings the code cites
    have = _sections(ROOT / "docs" / "mathematics.md")
    assert {"2", "3", "6", "9", "10.2", "10.3"} <= have
    assert "99" not in have


def test_the_readme_lists_every_page_of_the_docs() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for page in sorted((ROOT / "docs").glob("*.md")):
        assert f"](docs/{page.name})" in readme, f"README does not list docs/{page.name}"
