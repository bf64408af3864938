"""The package's layering, read from its source with ``ast``: imports go only
downward (spec → symbolic plant → linear model → design → export / simulation).

* ``symfdi.models`` and ``symfdi.analysis`` import nothing of ``observers``,
  ``simulation``, ``export`` or the CLI;
* ``symfdi.observers`` imports nothing of ``simulation``, ``export`` or the CLI;
* ``symfdi.export`` and ``symfdi.simulation`` do not import each other;
* workflows that combine designs with simulation or export (``pipeline``,
  ``api``, and any other module or subpackage not named in :data:`LAYERS`)
  sit above them, below the CLI;
* nothing imports ``symfdi.cli``.

Every import counts: module-level and inside functions, absolute and
relative, ``from symfdi import name`` resolved through ``symfdi.__init__``'s
lazy table.  Only imports under ``if TYPE_CHECKING:`` are skipped (they are
for annotations and never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "symfdi"

#: Rank of each part of the package: a module may import its own part and
#: parts of a lower rank, never a higher one or another part of its rank.
LAYERS = {
    "symfdi": 0, "symfdi.errors": 0, "symfdi._numerics": 0, "symfdi._io": 0,
    "symfdi._files": 0,
    "symfdi.models": 1,
    "symfdi.analysis": 2,
    "symfdi.observers": 3,
    "symfdi.spec": 4,
    "symfdi.export": 5, "symfdi.simulation": 5,
    "symfdi.diagnosis": 6,   # a workflow: designs (pipeline, api) and their analysis
    "symfdi.uncertainty": 6,  # a workflow: sweeps of the designs over parameters (issue 18)
    "symfdi.scheduling": 6,   # a workflow: gain-scheduled observers over operating points
    # workflows (pipeline, api, and unlisted subpackages): WORKFLOW
    "symfdi.cli": 7,
}
WORKFLOW = 6
#: Parts of rank 0 are one group (small shared helpers may use each other), and
#: so are the workflows (one may build on another: the API on the pipeline).
SHARED = 0


def module_files(root: Path = PACKAGE) -> dict[str, Path]:
    """Every module of the package: dotted name → file."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def part(module: str) -> str:
    """The part of the package a module belongs to (the key of :data:`LAYERS`)."""
    bits = module.split(".")
    for k in range(len(bits), 1, -1):      # "symfdi" itself is only the root package
        if ".".join(bits[:k]) in LAYERS:
            return ".".join(bits[:k])
    return ".".join(bits[:2])


def rank(p: str) -> int:
    if p in LAYERS:
        return LAYERS[p]
    if p.startswith("symfdi._"):       # a private shared helper module
        return SHARED
    return WORKFLOW


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _lazy_table(files: dict[str, Path]) -> dict[str, str]:
    """``symfdi.__init__``'s ``_LAZY``: attribute → module it comes from."""
    tree = ast.parse(files["symfdi"].read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "_LAZY"
                                                for t in node.targets):
            table = {}
            for key, value in zip(node.value.keys, node.value.values):
                if key is None:        # {**{name: (...) for name in ...}}
                    comp = value
                    names = ast.literal_eval(comp.generators[0].iter)
                    mod = ast.literal_eval(comp.value.elts[0])
                    table.update({n: mod for n in names})
                else:
                    table[ast.literal_eval(key)] = ast.literal_eval(value)[0]
            return table
    return {}


def imports(module: str, path: Path, files: dict[str, Path],
            lazy: dict[str, str]) -> list[tuple[int, str]]:
    """(line, imported symfdi module) for every import of ``module``."""
    is_pkg = path.name == "__init__.py"
    package = module if is_pkg else module.rpartition(".")[0]
    out: list[tuple[int, str]] = []

    def visit(node):
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names if a.name.split(".")[0] ==
                       "symfdi")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "symfdi":
                for a in node.names:
                    sub = f"{target}.{a.name}"
                    if sub in files:
                        out.append((node.lineno, sub))
                    elif target == "symfdi" and a.name in lazy:
                        out.append((node.lineno, lazy[a.name]))
                    else:
                        out.append((node.lineno, target))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), str(path)))
    return out


def upward_edges(files: dict[str, Path]) -> list[str]:
    """Every import that breaks the layering, as one line of text each."""
    lazy = _lazy_table(files)
    root = files["symfdi"].parent.parent
    bad = []
    for module, path in files.items():
        src = part(module)
        for line, target in imports(module, path, files, lazy):
            dst = part(target)
            if dst == src:
                continue
            why = None
            if dst == "symfdi.cli":
                why = "nothing imports the CLI"
            elif rank(dst) > rank(src):
                why = f"upward: {dst} (rank {rank(dst)}) is above {src} (rank {rank(src)})"
            elif rank(dst) == rank(src) not in (SHARED, WORKFLOW):
                why = f"sideways: {src} and {dst} are separate parts of one layer"
            if why:
                rel = path.relative_to(root)
                bad.append(f"{rel}:{line}: {module} imports {target} ({why})")
    return bad


def test_the_package_has_no_upward_import():
    bad = upward_edges(module_files())
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_every_module_is_read():
    files = module_files()
    assert {"symfdi", "symfdi.observers.form", "symfdi.observers.registry",
            "symfdi.simulation.forms", "symfdi.export.equations", "symfdi.cli"} <= set(files)
    lazy = _lazy_table(files)
    assert lazy["register_kind"] == "symfdi.observers" and lazy["to_control"] == \
        "symfdi.export.control"


# -- the checker itself, on a planted copy of the package ---------------------------------
PLANTED = {
    "symfdi/observers/form.py": ("from symfdi.export.equations import observer_rhs\n",
                                 "symfdi.observers.form imports symfdi.export.equations "
                                 "(upward"),
    "symfdi/models/linear.py": ("def f():\n    from ..observers import registry\n",
                                "symfdi.models.linear imports symfdi.observers.registry "
                                "(upward"),
    "symfdi/simulation/forms.py": ("def f():\n    import symfdi.export._c\n",
                                   "symfdi.simulation.forms imports symfdi.export._c "
                                   "(sideways"),
    "symfdi/export/control.py": ("from symfdi import simulate\n",
                                 "symfdi.export.control imports symfdi.api (upward"),
    "symfdi/pipeline.py": ("from symfdi.cli import main\n",
                           "symfdi.pipeline imports symfdi.cli (nothing imports the CLI)"),
}


@pytest.mark.parametrize("rel", sorted(PLANTED))
def test_a_planted_upward_import_is_named(rel, tmp_path):
    import shutil

    copy = tmp_path / "symfdi"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    text, message = PLANTED[rel]
    target = tmp_path / rel
    target.write_text(target.read_text() + "\n" + text)
    bad = upward_edges(module_files(copy))
    assert len(bad) == 1 and message in bad[0], bad
    assert bad[0].startswith(rel + ":")


def test_type_checking_imports_are_skipped(tmp_path):
    import shutil

    copy = tmp_path / "symfdi"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    target = copy / "observers" / "base.py"
    target.write_text(target.read_text() + "\nfrom typing import TYPE_CHECKING\n"
                      "if TYPE_CHECKING:\n    from symfdi.simulation.run import prepare\n")
    assert upward_edges(module_files(copy)) == []


def test_one_observer_form_and_one_injection_class():
    """The observer equations live in the core: one ObserverForm, one Injection
    (symfdi.observers.form); the simulation extends the form, nobody redefines it."""
    found: dict[str, list[str]] = {"ObserverForm": [], "Injection": []}
    for module, path in module_files().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and node.name in found:
                found[node.name].append(module)
    assert found == {"ObserverForm": ["symfdi.observers.form"],
                     "Injection": ["symfdi.observers.form"]}

    from symfdi.observers.form import ObserverForm
    from symfdi.simulation.forms import SimulationForm

    assert issubclass(SimulationForm, ObserverForm)
