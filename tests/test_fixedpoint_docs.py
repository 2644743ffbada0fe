"""Every public fixedpoint callable documents each of its parameters (numpydoc)."""
import inspect

import pytest

import fixedpoint as fx
import fixedpoint.kernels as kernels
import fixedpoint.qformat as qformat
import fixedpoint.range_analysis as ra


def _public():
    for mod in (fx, kernels):
        for name in mod.__all__:
            obj = getattr(mod, name)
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
    """The mode table lives once, in fixedpoint.qformat; the package docstring points to it."""
    for word in ("Floor", "TRN", "Zero", "TRN_ZERO", "Nearest", "RND", "Round", "RND_INF",
                 "Convergent", "RND_CONV", "Saturate", "SAT", "Wrap", "WRAP"):
        assert word in qformat.__doc__, word
    assert "fixedpoint.qformat" in fx.__doc__
    assert ra.__doc__ and kernels.__doc__
