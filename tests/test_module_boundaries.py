"""No private name crosses a module boundary inside ``src/motion4d`` (issue 11).

The rule, checked on every ``import`` / ``from ... import`` statement of every module
(parsed with `ast`, function-local imports included):

* A name or module is *private* when its last component starts with ``_`` (dunders such
  as ``__version__`` excepted).
* ``from motion4d.P.M import _name`` is allowed only when ``M`` is itself a private
  module (``_common.py``, ``_kernels.py``, ...) of the importer's own subpackage ``P``:
  a subpackage's internal modules are its shared machinery.
* ``import motion4d.P._M`` / ``from motion4d.P import _M`` (a private module) is allowed
  only from inside the subpackage ``P``.
* The package-wide internal modules ``motion4d._validate`` and ``motion4d._registry``
  may be imported from anywhere (their names are public).
* A module may of course use its own private names; tests and benchmarks are not scanned
  (tests may exercise internals).

`ALLOWED` lists the crossings left in files that other work owns at the time of writing.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE_INTERNALS = {"motion4d._validate", "motion4d._registry"}

# Crossings tolerated for a while, each with the issue that removes it (none today).
ALLOWED: set[tuple[str, str]] = set()


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _subpackage(module: str, is_package: bool) -> str:
    """The package that holds `module` (the module itself for an ``__init__``)."""
    return module if is_package else module.rpartition(".")[0]


def _resolve(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if node.level == 0:
        return node.module or ""
    base = _subpackage(module, is_package).split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def crossings(src: Path = SRC) -> list[tuple[str, str]]:
    """``(importer module, imported dotted name)`` for every forbidden private import."""
    found = []
    for path in sorted((src / "motion4d").rglob("*.py")):
        module = _module_name(path, src)
        is_package = path.name == "__init__.py"
        own = _subpackage(module, is_package)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
                for target in targets:
                    if not target.startswith("motion4d") or target in PACKAGE_INTERNALS:
                        continue
                    parent, _, last = target.rpartition(".")
                    if _private(last) and parent != own:
                        found.append((module, target))
            elif isinstance(node, ast.ImportFrom):
                source = _resolve(node, module, is_package)
                if not source.startswith("motion4d") or source in PACKAGE_INTERNALS:
                    continue
                parent, _, last = source.rpartition(".")
                for alias in node.names:
                    name = alias.name
                    if source == module:
                        continue
                    if _private(last):
                        # an internal module: only its own subpackage may import it
                        if parent != own:
                            found.append((module, f"{source}.{name}"))
                    elif _private(name):
                        # a private name of a public module, or a private submodule of
                        # a package imported from outside it
                        if not (source == own and _is_module(src, source, name)):
                            found.append((module, f"{source}.{name}"))
    return found


def _is_module(src: Path, package: str, name: str) -> bool:
    base = src.joinpath(*package.split("."))
    return (base / f"{name}.py").is_file() or (base / name / "__init__.py").is_file()


def test_no_private_name_crosses_a_module_boundary():
    bad = [c for c in crossings() if c not in ALLOWED]
    assert not bad, "private names imported across modules:\n" + "\n".join(
        f"  {importer}: {name}" for importer, name in bad
    )


def test_allowed_crossings_still_exist():
    # an entry that no longer occurs must leave the list
    assert ALLOWED <= set(crossings())


def test_the_scanner_sees_a_crossing(tmp_path):
    root = tmp_path / "motion4d"
    (root / "a").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "a" / "__init__.py").write_text("from motion4d.a import _common\n")
    (root / "a" / "_common.py").write_text("def helper(): ...\n")
    (root / "a" / "x.py").write_text("def _hidden(): ...\n")
    (root / "a" / "y.py").write_text(
        "from motion4d.a._common import helper\nfrom motion4d._validate import check_int\n"
        "def f():\n    from .x import _hidden\n"
    )
    (root / "b.py").write_text("import motion4d.a._common\nfrom motion4d.a import _common\n")
    assert sorted(crossings(tmp_path)) == [
        ("motion4d.a.y", "motion4d.a.x._hidden"),
        ("motion4d.b", "motion4d.a._common"),
        ("motion4d.b", "motion4d.a._common"),
    ]
