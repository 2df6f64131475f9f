"""Every public function, class and method of bikeopt has a numpydoc docstring that fits it.

Modelled on python-control's ``control/tests/docstrings_test.py``, which walks the package and
looks for undocumented arguments; the docstrings here are parsed by numpydoc's own validator
(:func:`numpydoc.validate.validate`, the checker numpydoc runs for Sphinx) rather than by
regular expressions, and only these of its checks are required:

- ``GL08`` a docstring exists; ``SS01`` it starts with a summary; ``SS06`` the summary is one
  line;
- ``PR01`` / ``PR02`` the "Parameters" (and "Other Parameters") section lists exactly the
  signature's parameters, ``self`` and ``cls`` excluded, ``*args`` as ``*args``; ``PR10`` a
  parameter line has a space before its colon (``x : float``), else numpydoc reads no type.

A function without parameters needs no section. A class documents its constructor in the
class docstring; a dataclass may do so in "Attributes" (the usual form for a record), which
must list every constructor field and may also list its other fields and properties (the
``Name(field: type, ...)`` text a dataclass gets in place of a missing docstring does not count).

Public means: a name without a leading underscore, defined in the module that is checked (not
imported into it); methods and properties are those a class defines itself (not inherited).
The CLI's ``register``/``run`` functions are checked like the rest: their argument is the
argparse object, which can be documented like any other.

All problems of a module are reported in one failure, so one run shows the whole list.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import functools
import importlib
import inspect
import pkgutil
import types
import warnings
from pathlib import PurePosixPath

import pytest
from numpydoc.docscrape import NumpyDocString, get_doc_object
from numpydoc.validate import validate

import bikeopt

# Modules the lead is rewriting (issue 12); their docstrings are fixed with the rewrite. Remove
# an entry when its module is done. Patterns are paths from the repository root, matched with
# fnmatch (``*`` also crosses ``/``); test_exclusions_name_existing_modules fails on a stale
# entry.
EXCLUDED = [
]

REQUIRED = ("GL08", "SS01", "SS06", "PR01", "PR02", "PR10")
"""numpydoc validation codes this test requires (numpydoc.validate.ERROR_MSGS has the text)."""


def _module_paths() -> dict[str, str]:
    """Module name -> its file's path from the repository root, for every bikeopt module."""
    paths = {"bikeopt": "bikeopt/__init__.py"}
    for info in pkgutil.walk_packages(bikeopt.__path__, "bikeopt."):
        parts = info.name.split(".")
        paths[info.name] = str(PurePosixPath(*parts, "__init__.py") if info.ispkg
                               else PurePosixPath(*parts[:-1], parts[-1] + ".py"))
    return paths


MODULES = _module_paths()


def _excluded(path: str) -> bool:
    return any(fnmatch.fnmatch(path, pattern) for pattern in EXCLUDED)


def _is_function(obj) -> bool:
    # functools.lru_cache and similar wrappers are not functions but carry the one they wrap.
    return inspect.isfunction(inspect.unwrap(obj)) if callable(obj) else False


def _public_objects(module: types.ModuleType):
    """(qualified name, object) for what ``module`` defines publicly."""
    for name, obj in vars(module).items():
        if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isclass(obj):
            yield from _class_objects(name, obj)
        elif _is_function(obj):
            yield name, obj


def _class_objects(qualname: str, cls: type):
    yield qualname, cls
    for name, attr in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(attr, (property, functools.cached_property)):
            yield f"{qualname}.{name}", attr
        elif isinstance(attr, (staticmethod, classmethod)) or _is_function(attr):
            # getattr binds a classmethod, so its signature no longer shows ``cls``.
            yield f"{qualname}.{name}", getattr(cls, name)
        elif inspect.isclass(attr) and attr.__qualname__ == f"{cls.__qualname__}.{name}":
            yield from _class_objects(f"{qualname}.{name}", attr)


def _record_fields(cls: type):
    """(constructor fields, every documentable attribute) of a dataclass, else None."""
    if not dataclasses.is_dataclass(cls):
        return None
    fields = dataclasses.fields(cls)
    others = {name for name, attr in vars(cls).items()
              if isinstance(attr, (property, functools.cached_property))}
    return {f.name for f in fields if f.init}, {f.name for f in fields} | others


def _generated_doc(cls: type) -> bool:
    # A dataclass without a docstring gets "Name(field: type, ...)" as its __doc__.
    try:
        text = cls.__name__ + str(inspect.signature(cls)).replace(" -> None", "")
    except (TypeError, ValueError):
        return False
    return cls.__doc__ == text


def _documented_names(doc: NumpyDocString, sections) -> set[str]:
    return {name.strip().replace("\\", "") for section in sections
            for names, _, _ in doc[section] for name in names.split(",")}


def _problems(obj) -> list[str]:
    """What the docstring of ``obj`` (a function, method, property or class) gets wrong."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            # Without show_class_members, numpydoc would fill an absent "Attributes" section
            # from the class's members, and a field with a default would count as documented.
            doc_object = get_doc_object(obj, config={"show_class_members": False})
            errors = validate(doc_object)["errors"]
        except Exception as exc:  # numpydoc refuses some malformed docstrings outright
            return [f"unreadable numpydoc docstring ({type(exc).__name__}: {exc})"]
    record = _record_fields(obj) if inspect.isclass(obj) else None
    if record and _generated_doc(obj):
        return ["GL08 The object does not have a docstring (only the signature dataclass "
                "writes in its place)"]
    skip = {"PR01", "PR02"} if record else set()
    found = [f"{code} {message}" for code, message in errors
             if code in REQUIRED and code not in skip]
    found += [f"numpydoc warning: {w.message}" for w in caught]
    if record and obj.__doc__:
        required, allowed = record
        documented = _documented_names(doc_object, ("Attributes", "Parameters",
                                                    "Other Parameters"))
        if missing := required - documented:
            found.append(f"fields not documented under Attributes: {sorted(missing)}")
        if unknown := documented - allowed:
            found.append(f"documented attributes that are not fields or properties: "
                         f"{sorted(unknown)}")
    return found


def module_problems(module: types.ModuleType) -> list[str]:
    """Every docstring problem of the public objects ``module`` defines, one line each."""
    lines = []
    for qualname, obj in _public_objects(module):
        lines += [f"{qualname}: {problem}" for problem in _problems(obj)]
    return lines


@pytest.mark.parametrize("name", sorted(MODULES))
def test_public_docstrings_match_signatures(name):
    if _excluded(MODULES[name]):
        pytest.skip("module being rewritten by the lead (EXCLUDED in test_docstrings.py)")
    problems = module_problems(importlib.import_module(name))
    assert not problems, (f"{name}: {len(problems)} docstring problem(s):\n  "
                          + "\n  ".join(problems))


def test_exclusions_name_existing_modules():
    stale = [p for p in EXCLUDED if not any(fnmatch.fnmatch(f, p) for f in MODULES.values())]
    assert not stale, f"EXCLUDED entries that match no bikeopt module: {stale}"


# --- the checker itself: each kind of mistake is found, a correct docstring passes -----------

def _undocumented(x):
    return x


def _two_line_summary():
    """Summary that goes on
    to a second line.
    """


def _missing_and_unknown(a, b, *args, **kwargs):
    """Summary.

    Parameters
    ----------
    a : int
        Documented.
    c : float
        Not a parameter.
    *args
        Documented with its star.
    """


def _no_space(a):
    """Summary.

    Parameters
    ----------
    a: int
        Missing the space before the colon.
    """


def _good(a, b=1.0, *, c=None):
    """Summary on one line.

    Parameters
    ----------
    a : int
        A.
    b, c : float, optional
        B and C [s].
    """


@dataclasses.dataclass
class _Record:
    """Record with one undocumented field.

    Attributes
    ----------
    x : float
        Documented.
    doubled : float
        A property may be listed too.
    y : int
        Not a field.
    """

    x: float
    z: int = 0
    cache: dict = dataclasses.field(default_factory=dict, init=False)

    @property
    def doubled(self) -> float:
        """Twice ``x``."""
        return 2 * self.x

    def scaled(self, factor):
        """Summary without the parameter section."""
        return factor * self.x

    @classmethod
    def make(cls):
        """Classmethod without parameters once bound: needs no section."""
        return cls(1.0)


@dataclasses.dataclass
class _Bare:
    """Record without an Attributes section."""

    a: int | None = None


@dataclasses.dataclass
class _NoDoc:
    b: float


class _Plain:
    """Class whose constructor parameter is not documented."""

    def __init__(self, size):
        self.size = size


def _fake_module() -> types.ModuleType:
    module = types.ModuleType(__name__)
    imported = functools.partial(print)  # not defined here: never checked
    for obj in (_undocumented, _two_line_summary, _missing_and_unknown, _no_space, _good,
                _Record, _Bare, _NoDoc, _Plain, imported):
        public = obj.__name__.lstrip("_") if hasattr(obj, "__name__") else "imported"
        setattr(module, public, obj)
    module.cached = functools.lru_cache(maxsize=None)(_undocumented)
    return module


def test_checker_finds_each_kind_of_mistake():
    found = module_problems(_fake_module())
    # (object, what its one line must contain): exactly these, nothing for good, Record.make,
    # Record.doubled or the imported partial.
    expected = [
        ("undocumented", ["GL08"]),
        ("cached", ["GL08"]),
        ("two_line_summary", ["SS06"]),
        ("missing_and_unknown", ["PR01", "'b'", "'**kwargs'"]),
        ("missing_and_unknown", ["PR02", "'c'"]),
        ("no_space", ["PR01", "'a'"]),
        ("no_space", ["PR02", "'a: int'"]),
        ("no_space", ["PR10"]),
        ("Record", ["fields not documented under Attributes", "['z']"]),
        ("Record", ["not fields or properties", "['y']"]),
        ("Record.scaled", ["PR01", "'factor'"]),
        ("Bare", ["fields not documented under Attributes", "['a']"]),
        ("NoDoc", ["GL08"]),
        ("Plain", ["PR01", "'size'"]),
    ]
    text = "\n".join(found)
    for name, parts in expected:
        hits = [line for line in found
                if line.startswith(f"{name}: ") and all(p in line for p in parts)]
        assert len(hits) == 1, (name, parts, text)
    assert len(found) == len(expected), text
    assert "'a'" not in next(line for line in found if "'**kwargs'" in line)
