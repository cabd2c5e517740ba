"""docs/ARCHITECTURE.md's package layout names every module of src/motion4d, and only those.

The layout block lists, under each subpackage's folder (``  io/``, ``  fourd/``, ...), the
``.py`` files it holds; a file named outside any folder line belongs to ``src/motion4d``
itself. ``__init__.py`` files need not be named (every subpackage has one).
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "motion4d"


def listed_modules(text: str) -> set[Path]:
    """Paths (relative to src/motion4d) that the layout block of the document names."""
    block = text.split("src/motion4d/\n", 1)[1].split("\nbenchmarks/", 1)[0]
    folder = ""
    out = set()
    for line in block.splitlines():
        head = re.match(r"  (\S+)", line)
        if head:  # a new entry: a folder ("io/") or a top-level file ("types.py")
            folder = head.group(1)[:-1] if head.group(1).endswith("/") else ""
        for name in re.findall(r"\b(\w+\.py)\b", line):
            if name != "__init__.py":
                out.add(Path(folder) / name)
    return out


def test_listed_modules_parser_on_a_known_block():
    text = (
        "src/motion4d/\n  __init__.py  v\n  types.py  t\n  io/  a.py, b.py\n      c.py (x.py)\n"
        "benchmarks/  z.py\n"
    )
    assert listed_modules(text) == {
        Path("types.py"),
        Path("io/a.py"),
        Path("io/b.py"),
        Path("io/c.py"),
        Path("io/x.py"),
    }


def test_architecture_file_map_is_true():
    listed = listed_modules((ROOT / "docs" / "ARCHITECTURE.md").read_text())
    actual = {p.relative_to(PACKAGE) for p in PACKAGE.rglob("*.py") if p.name != "__init__.py"}
    assert not listed - actual, f"listed but missing: {sorted(map(str, listed - actual))}"
    assert not actual - listed, f"modules not in the map: {sorted(map(str, actual - listed))}"
