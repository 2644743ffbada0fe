"""Import cycles: the strongly connected components of the import graph of the four packages.

Every import counts (module level and inside functions); a package's import of its own children does not.
The same check from the command line: ``python tests/test_import_cycles.py`` prints the components.
The test holds the vehicle rooms free of cycles; once no component is left anywhere it becomes
``assert not cycles(import_graph())``.
"""
import ast
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("fixedpoint", "sim_plant", "firmware_py", "hil_bridge")


def import_graph(root=ROOT) -> dict:
    """{module: set of modules of the four packages it imports}."""
    files = {}
    for pkg in PACKAGES:
        for f in (root / pkg).rglob("*.py"):
            parts = list(f.relative_to(root).with_suffix("").parts)
            files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    graph = {}
    for mod, f in files.items():
        is_pkg = f.name == "__init__.py"
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                base = base[:len(base) - node.level + 1] if node.level else []
                prefix = ".".join(base + ([node.module] if node.module else []))
                names = [prefix + "." + a.name for a in node.names]
            else:
                continue
            for d in names:
                while d not in files and "." in d:
                    d = d.rsplit(".", 1)[0]
                if d in files and d != mod and not d.startswith(mod + "."):
                    deps.add(d)
        graph[mod] = deps
    return graph


def cycles(graph) -> list:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            visit(v)
    return sorted(out)


def test_no_import_cycle_through_the_vehicle():
    found = cycles(import_graph())
    assert not [c for c in found if any(m.startswith("firmware_py.vehicle") for m in c)], found


if __name__ == "__main__":
    for c in cycles(import_graph()):
        print(len(c), c)
