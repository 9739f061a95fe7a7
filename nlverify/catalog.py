"""The shipped catalog: the specs of the report, with their titles and sources.

They are package data (:data:`nlverify.spec.package_data.SPECS_DIR`), so an installed
nlverify lists and checks them from any folder.
"""

from __future__ import annotations

from pathlib import Path

from nlverify.spec.load import load_spec_file
from nlverify.spec.package_data import SPECS_DIR


def catalog(directory: Path = SPECS_DIR) -> list[dict[str, str]]:
    """Name, file, path, title and source of every spec in ``directory``.

    ``file`` is the name in the repository (``specs/example11.yaml``), ``path`` where the
    file is (inside the installed package when nlverify is installed).
    """
    entries = []
    for path in sorted(directory.glob("*.yaml")):
        spec = load_spec_file(path).spec
        entries.append({"name": spec.name, "file": f"specs/{path.name}", "path": str(path),
                        "title": spec.title, "source": spec.source})
    return entries
