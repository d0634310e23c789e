"""The code's own rules, checked on the source: one direction of dependencies, no import cycles,
kernels with few arguments, a registry every command agrees with, no references to documents
outside the repository.

Imports are read with ``ast`` (function-level imports included), so a lazy import that closes
a cycle counts as much as a top-level one.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fixedpoint", "templates", "cnn_array", "haptics")
#: what each package may import of the others (fixedpoint <- templates <- cnn_array -> haptics); the
#: haptics package reads its YAML files through the project's one guarded reader and nothing else
ALLOWED = {"fixedpoint": set(), "templates": {"fixedpoint"}, "haptics": {"templates.yamlio"},
           "cnn_array": {"fixedpoint", "templates", "haptics"}}
MAX_KERNEL_ARGS = 15


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            rel = p.relative_to(ROOT).with_suffix("")
            name = ".".join(rel.parts)
            out[name[: -len(".__init__")] if name.endswith(".__init__") else name] = p
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(mod: str, path: Path) -> set[str]:
    """Project modules ``mod`` imports anywhere in its file."""
    tree = ast.parse(path.read_text())
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        for n in names:
            r = _resolve(n)
            # a package's own __init__ is imported by its submodules implicitly: not an edge
            if r and r != mod and not mod.startswith(r + "."):
                out.add(r)
    return out


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def test_no_import_cycles():
    """Tarjan's strongly connected components of the module graph: none larger than one module."""
    index, low, stack, on, cycles = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_dependencies_run_one_way():
    def allowed(m: str, t: str) -> bool:
        ok = ALLOWED[m.split(".")[0]]
        return t.split(".")[0] == m.split(".")[0] or t.split(".")[0] in ok or t in ok
    bad = [(m, t) for m, ts in GRAPH.items() for t in ts if not allowed(m, t)]
    assert not bad, f"imports against the direction fixedpoint <- templates <- cnn_array -> haptics: {bad}"


def _kernels():
    for mod, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and any(
                    "njit" in ast.unparse(d) or "jit(" in ast.unparse(d) for d in node.decorator_list):
                yield f"{mod}.{node.name}", len(node.args.args)


def test_kernels_take_few_arguments():
    found = list(_kernels())
    assert len(found) > 20                                  # the walk sees the kernels
    wide = [(k, n) for k, n in found if n > MAX_KERNEL_ARGS]
    assert not wide, f"numba kernels with more than {MAX_KERNEL_ARGS} arguments (group them): {wide}"


def test_every_command_and_scene_knows_every_level():
    from cnn_array import levels
    from cnn_array.commands import run
    from cnn_array.scene import MODELS
    assert tuple(MODELS) == levels.names() == tuple(run.MODELS)
    for name in levels.names():
        lv = levels.get(name)
        assert lv.name == name and lv.summary


@pytest.mark.parametrize("folder", ["cnn_array", "templates", "fixedpoint", "haptics", "docs", "tests", "rtl", "bench",
                                    "README.md"])
def test_no_reference_to_documents_outside_the_repository(folder):
    # the outside design document and its folder, spelled in pieces so this test does not cite them itself
    doc, folder_name = "DES" + "IGN", "sha" + "red"
    pat = re.compile(doc + r"(\.md)?( section)? ?§?\d|" + folder_name + "/" + doc + r"|\.\./" + folder_name)
    where = ROOT / folder
    files = [where] if where.is_file() else sorted(where.rglob("*"))
    hits = [f"{p.relative_to(ROOT)}:{i + 1}" for p in files
            if p.suffix in (".py", ".md", ".yaml", ".v", ".vh") and p.name != Path(__file__).name
            for i, line in enumerate(p.read_text(errors="replace").splitlines()) if pat.search(line)]
    assert not hits, f"cite the repository's own docs instead: {hits[:10]}"
