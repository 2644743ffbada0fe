"""Import cycles: the strongly connected components of the import graph of the four packages.

Every import counts (module level and inside functions); a package's import of its own children does not.
The same check from the command line: ``python tests/test_import_cycles.py`` prints the components.
A lazy import inside a function that closes a loop is still a cycle: the rooms are layered instead.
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


def test_no_import_cycle():
    found = cycles(import_graph())
    assert found == [], f"import cycles (strongly connected components): {found}"


def test_packages_are_layered():
    """fixedpoint and sim_plant import no other project package, firmware_py only fixedpoint (CONTRIBUTING)."""
    allowed = {"fixedpoint": set(), "sim_plant": set(), "firmware_py": {"fixedpoint"},
               "hil_bridge": {"fixedpoint", "sim_plant", "firmware_py"}}
    wrong = [(m, d) for m, deps in import_graph().items() for d in deps
             if d.split(".")[0] not in allowed[m.split(".")[0]] | {m.split(".")[0]}]
    assert wrong == []


def test_the_checker_finds_cycles():
    """The checker itself: a two-module loop and a three-module loop are found, a chain is not; and a lazy
    import inside a function is an edge like any other."""
    g = {"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": set(), "e": {"f"}, "f": {"g"}, "g": {"e"}}
    assert cycles(g) == [["a", "b"], ["e", "f", "g"]]
    graph = import_graph()
    assert "firmware_py.targets.c_vehicle" in graph["firmware_py.vehicle.firmware"]     # imported inside init()


if __name__ == "__main__":
    for c in cycles(import_graph()):
        print(len(c), c)
