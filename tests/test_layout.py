"""The package's layout is its architecture: imports run only downward, rooms stay small.

The layers, bottom to top, are the folders of ``twomass/`` in ``LAYERS``
(``ARCHITECTURE.md`` draws them). A module may import its own layer and any
below it; the one exception is a result's ``.plot()`` convenience method, which
imports :mod:`twomass.analysis.plots` lazily inside a method named ``plot``
(as xarray's accessors do).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "twomass"

#: bottom to top
LAYERS = ["core", "storage", "plant", "design", "rig", "analysis", "identification", "scale", "lab", "cli"]
#: the one import allowed upward, and where
ACCESSOR = ("twomass.analysis.plots", "plot")
MAX_FUNCTION_LINES = 100
MAX_COMMAND_LINES = 60


def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py"))


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def _module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path, root: Path):
    """(imported module, enclosing function name or None, line) for every twomass import of a file."""
    tree = ast.parse(path.read_text())
    name = _module_name(path, root)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]

    def visit(node, func):
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) else func
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                targets = [mod] if child.module else [f"{mod}.{a.name}" for a in child.names]
                for t in targets:
                    if t.startswith("twomass"):
                        yield t, func, child.lineno
            elif isinstance(child, ast.Import):
                for a in child.names:
                    if a.name.startswith("twomass"):
                        yield a.name, func, child.lineno
            yield from visit(child, inner)

    yield from visit(tree, None)


def test_every_module_lives_in_a_layer_folder():
    loose = [p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py"]
    assert loose == [], f"modules outside the layer folders: {loose}"
    folders = sorted(p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    assert sorted(LAYERS) == folders


def _upward(paths, root: Path) -> list[str]:
    """Every import of a higher layer's module in ``paths`` (files under ``root/twomass``)."""
    upward = []
    for path in paths:
        here = _layer(_module_name(path, root))
        if here is None:  # the root package: its lazy names may point anywhere
            continue
        for target, func, line in _imports(path, root):
            there = _layer(target)
            if there is None or LAYERS.index(there) <= LAYERS.index(here):
                continue
            if target.startswith(ACCESSOR[0]) and func == ACCESSOR[1]:
                continue
            upward.append(f"{path.relative_to(root)}:{line} ({here}) imports {target} ({there})")
    return upward


def test_imports_run_only_downward():
    upward = _upward(_modules(), PACKAGE.parent)
    assert upward == [], "imports from a higher layer:\n" + "\n".join(upward)


def test_the_checker_sees_an_upward_import(tmp_path):
    """The test above can fail: an upward import is reported, the accessor and a downward one are not."""
    core = tmp_path / "twomass" / "core"
    core.mkdir(parents=True)
    (core / "x.py").write_text("def f():\n    from twomass.design import lp\n")
    (core / "y.py").write_text(
        "from . import x\n\n\ndef plot():\n    from twomass.analysis.plots import Plot\n"
    )
    (core / "z.py").write_text("def draw():\n    from ..analysis.plots import Plot\n")
    found = _upward([core / "x.py", core / "y.py", core / "z.py"], tmp_path)
    assert found == [
        "twomass/core/x.py:2 (core) imports twomass.design (design)",
        "twomass/core/z.py:2 (core) imports twomass.analysis.plots (analysis)",
    ]


def _functions():
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                yield path, node, node.end_lineno - node.lineno + 1


def test_no_function_is_over_100_lines():
    long = [
        f"{p.relative_to(PACKAGE.parent)}:{n.lineno} {n.name} ({size} lines)"
        for p, n, size in _functions()
        if size > MAX_FUNCTION_LINES
    ]
    assert long == []


@pytest.mark.parametrize("path", sorted((PACKAGE / "cli").glob("*.py")), ids=lambda p: p.name)
def test_every_command_body_is_short(path):
    long = [
        f"{n.name} ({n.end_lineno - n.lineno + 1} lines)"
        for n in ast.walk(ast.parse(path.read_text()))
        if isinstance(n, ast.FunctionDef) and n.end_lineno - n.lineno + 1 > MAX_COMMAND_LINES
    ]
    assert long == []


def test_architecture_md_shows_every_module():
    """ARCHITECTURE.md draws the tree: every folder and module of the package is in it."""
    text = (PACKAGE.parent / "ARCHITECTURE.md").read_text()
    missing = [
        str(p.relative_to(PACKAGE))
        for p in _modules()
        if p.name not in ("__init__.py", "__main__.py") and p.name not in text
    ]
    missing += [f"{d}/" for d in LAYERS if f"{d}/" not in text]
    assert missing == []
