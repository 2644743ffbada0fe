"""The target names live in one place: no list, tuple, set or dict of target names outside the registry."""
import ast
import pathlib

from firmware_py.targets.registry import TARGETS, get_target, target_names

ROOT = pathlib.Path(__file__).resolve().parents[1]
REGISTRY = ROOT / "firmware_py" / "targets" / "registry.py"
NAMES = set(TARGETS)


def _name_lists(path: pathlib.Path) -> list[str]:
    """'file:line' of every collection display holding two or more target-name literals."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            items = node.elts
        elif isinstance(node, ast.Dict):
            items = [k for k in node.keys if k is not None]
        else:
            continue
        named = [e.value for e in items if isinstance(e, ast.Constant) and e.value in NAMES]
        if len(named) >= 2:
            out.append(f"{path.relative_to(ROOT)}:{node.lineno} {named}")
    return out


def test_no_target_list_outside_the_registry():
    found = []
    for pkg in ("fixedpoint", "sim_plant", "firmware_py", "hil_bridge", "benchmarks"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if path != REGISTRY:
                found += _name_lists(path)
    assert found == [], "lists of target names belong in firmware_py/targets/registry.py: " + "; ".join(found)


def test_the_finder_sees_a_list():
    p = ROOT / "tests" / "_tmp_target_list.py"
    p.write_text('A = ("f64", "c-f32")\nB = {"fx32": 1, "analog": 2}\nC = "f64"\n')
    try:
        assert len(_name_lists(p)) == 2
    finally:
        p.unlink()


def test_registry_parses_every_listed_name_and_fx_words():
    for name in target_names(listed=False):
        assert get_target(name).name == name and get_target(get_target(name)) is get_target(name)
    assert get_target("fx12").word_bits == 12 and get_target("fx12").is_fixed
    for bad in ("fx7", "fx33", "f16", "", "C-F32"):
        try:
            get_target(bad)
        except ValueError as e:
            assert "\n" not in str(e)
        else:
            raise AssertionError(bad)
