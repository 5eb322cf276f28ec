"""Sections of ``docs/results.md`` owned by one benchmark script each.

A section lies between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``; writing it replaces
only that text (or appends the section), so several scripts share the file.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results.md"
TITLE = "# Benchmark results\n\nEach section is written by the script it names (see the README).\n"


def write_section(name: str, text: str, path: Path = RESULTS) -> Path:
    """Put ``text`` between the markers of section ``name`` in ``path`` (created if missing)."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    block = f"{begin}\n{text.strip()}\n{end}"
    old = path.read_text() if path.exists() else TITLE
    if begin in old and end in old:
        head, rest = old.split(begin, 1)
        new = head + block + rest.split(end, 1)[1]
    else:
        new = old.rstrip("\n") + "\n\n" + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(new)
    return path
