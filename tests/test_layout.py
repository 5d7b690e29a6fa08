"""The package's layout as the README draws it: every module of ``jaxplan/`` in one row of its
Layout section, every import (the lazy ones inside functions included) pointing to a row
below, and no module, script or test importing another module's private name."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODULES = sorted(p.stem for p in (ROOT / "jaxplan").glob("*.py") if p.stem != "__init__")


def _rows() -> list[list[str]]:
    """The Layout section's rows of module names, top (the command line) first."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Layout") :]
    block = re.search(r"```\n(.*?)```", section, re.S).group(1)
    rows, row = [], []
    for line in block.splitlines():
        if line.strip() == "|":  # a row ends
            rows.append(row)
            row = []
        elif line and not line[0].isspace():
            first = line.split()[0]
            row += [n.strip() for n in line.split(",")] if first.endswith(",") else [first]
    return [*rows, row]


def _imports(path: Path) -> set[str]:
    """The jaxplan modules that a module of the package imports, anywhere in it (not those
    imported only for type checkers)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()

    def visit(node, typing_only=False):
        for child in ast.iter_child_nodes(node):
            typing = typing_only or (
                isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test)
            )
            if isinstance(child, ast.ImportFrom) and child.level == 1 and not typing:
                names = [child.module] if child.module else [a.name for a in child.names]
                found.update(n.split(".")[0] for n in names)
            visit(child, typing)

    visit(tree)
    return found & set(MODULES)


def test_the_readme_layout_names_every_module_once_and_every_import_points_down():
    rows = _rows()
    named = [m for row in rows for m in row]
    assert sorted(named) == MODULES, set(named) ^ set(MODULES)
    row_of = {m: i for i, row in enumerate(rows) for m in row}
    upward = [
        f"{m} imports {n}"
        for m in MODULES
        for n in sorted(_imports(ROOT / "jaxplan" / f"{m}.py"))
        if row_of[n] <= row_of[m]
    ]
    assert not upward, upward


def _private_uses(path: Path) -> list[str]:
    """``from jaxplan... import _name`` and ``module._name`` of an imported jaxplan module
    (not JAX's own private attributes of a public function, e.g. ``solve_seeds._cache_size``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    modules, uses = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (
            node.level or (node.module or "").startswith("jaxplan")
        ):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    uses.append(f"{path.name}:{node.lineno} imports {alias.name}")
                if alias.name in MODULES:  # from jaxplan import planner
                    modules.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            modules.update(
                (a.asname or a.name).split(".")[0]
                for a in node.names
                if a.name.startswith("jaxplan")
            )
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
            and isinstance(node.value, ast.Name)
            and node.value.id in modules
        ):
            uses.append(f"{path.name}:{node.lineno} uses {node.value.id}.{node.attr}")
    return uses


def test_no_module_script_or_test_uses_a_private_name_of_another_module():
    files = [
        *(ROOT / "jaxplan").glob("*.py"),
        *(ROOT / "scripts").glob("*.py"),
        *(ROOT / "tests").glob("*.py"),
    ]
    uses = [use for path in sorted(files) for use in _private_uses(path)]
    assert not uses, uses
