"""The shipped catalog: the specs in specs/ with their titles and sources."""

from __future__ import annotations

from pathlib import Path

from nlverify.spec.load import load_spec_file

SPECS_DIR = Path(__file__).resolve().parent.parent / "specs"


def catalog(directory: Path = SPECS_DIR) -> list[dict[str, str]]:
    """Name, file, title and source of every spec in ``directory``."""
    entries = []
    for path in sorted(directory.glob("*.yaml")):
        spec = load_spec_file(path).spec
        entries.append({"name": spec.name, "file": f"specs/{path.name}", "title": spec.title,
                        "source": spec.source})
    return entries
