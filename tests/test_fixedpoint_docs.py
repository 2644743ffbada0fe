"""Every public fixedpoint callable documents each of its parameters (numpydoc)."""
import inspect

import pytest

import fixedpoint as fx
import fixedpoint.range_analysis as ra


def _public():
    for name in fx.__all__:
        obj = getattr(fx, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            yield name, obj


def _check(func, doc, where):
    assert doc and doc.strip(), f"{where}: no docstring"
    for p in inspect.signature(func).parameters.values():
        if p.name in ("self", "cls") or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        assert p.name in doc, f"{where}: parameter {p.name!r} undocumented"


@pytest.mark.parametrize("name,obj", list(_public()), ids=lambda v: v if isinstance(v, str) else "")
def test_public_api_documents_parameters(name, obj):
    if inspect.isfunction(obj):
        _check(obj, obj.__doc__, name)
        return
    if issubclass(obj, (str,)):          # enums
        assert obj.__doc__
        return
    if "__init__" in vars(obj):
        _check(obj.__init__, obj.__doc__, f"{name}.__init__")
    if "__call__" in vars(obj):
        _check(obj.__call__, obj.__call__.__doc__, f"{name}.__call__")


def test_module_docstrings_have_mode_table():
    for mod in (fx, fx.qformat):
        doc = mod.__doc__
        for word in ("Floor", "TRN", "Zero", "TRN_ZERO", "Nearest", "RND", "Round", "RND_INF",
                     "Convergent", "RND_CONV", "Saturate", "SAT", "Wrap", "WRAP"):
            assert word in doc, (mod.__name__, word)
    assert ra.__doc__
