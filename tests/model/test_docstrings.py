"""Every public function, class and method of drgmm_core has a numpydoc docstring, read with numpydoc's own parser.

What is asked where it applies: a docstring; a function or method that takes parameters has a "Parameters" section
naming each of them; one that returns something (an annotation other than None, or a ``return <value>`` where
there is no annotation) has "Returns" or "Yields"; a class whose constructor takes parameters names them under
"Parameters" (a dataclass or named tuple may name its fields under "Attributes" instead). Public means: no leading
underscore, defined in the module (or class) where it is found. Properties need a docstring only.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import pkgutil
import textwrap
import warnings

import pytest

numpydoc_docscrape = pytest.importorskip("numpydoc.docscrape")

import drgmm_core  # noqa: E402

def core_modules() -> list[str]:
    """Every module of drgmm_core, the package itself included."""
    names = [drgmm_core.__name__]
    for info in pkgutil.walk_packages(drgmm_core.__path__, prefix=drgmm_core.__name__ + "."):
        names.append(info.name)
    return sorted(names)


def parse(doc: str):
    """numpydoc's sections of a docstring; a section numpydoc does not know fails the test, it does not warn."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return numpydoc_docscrape.NumpyDocString(doc)


def documented_names(section) -> set[str]:
    """The names a Parameters/Attributes section lists ("a, b : int" names two; "*args" names args)."""
    names = set()
    for item in section:
        for name in item.name.split(","):
            name = name.strip().lstrip("*")
            if name:
                names.add(name)
    return names


def returns_value(func) -> bool:
    """Whether a function returns something: its return annotation when it has one, else a ``return <value>`` or
    a ``yield`` in its own body (not in a nested function)."""
    ann = inspect.signature(func).return_annotation
    if ann is not inspect.Signature.empty:
        return ann not in (None, "None", type(None))
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    except (OSError, TypeError, SyntaxError):
        return False
    body = tree.body[0]

    def walk(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
                continue
            yield child
            yield from walk(child)

    return any((isinstance(n, ast.Return) and n.value is not None) or isinstance(n, (ast.Yield, ast.YieldFrom))
               for n in walk(body))


def parameter_names(func, skip_first: bool) -> list[str]:
    """The parameters a caller passes (self/cls left out)."""
    params = list(inspect.signature(func).parameters.values())
    if skip_first and params:
        params = params[1:]
    return [p.name for p in params]


def function_problems(where: str, func, skip_first: bool = False) -> list[str]:
    """What the docstring of one function or method lacks."""
    doc = func.__doc__
    if not doc or not doc.strip():
        return [f"{where}: no docstring"]
    try:
        parsed = parse(inspect.cleandoc(doc))
    except Exception as exc:  # noqa: BLE001 - numpydoc's parse error is the finding
        return [f"{where}: numpydoc cannot parse it ({exc})"]
    out = []
    names = parameter_names(func, skip_first)
    if names:
        missing = [n for n in names if n not in documented_names(parsed["Parameters"])]
        if missing:
            out.append(f"{where}: Parameters does not name {missing}")
    if returns_value(func) and not (parsed["Returns"] or parsed["Yields"]):
        out.append(f"{where}: no Returns section")
    return out


def is_record(cls) -> bool:
    """A dataclass or a named tuple: its fields are its constructor's parameters."""
    return dataclasses.is_dataclass(cls) or (issubclass(cls, tuple) and hasattr(cls, "_fields"))


def class_problems(where: str, cls) -> list[str]:
    """What the docstring of one class lacks (its constructor's parameters), then its public methods'."""
    doc = cls.__doc__
    if not doc or not doc.strip():
        return [f"{where}: no docstring"]
    try:
        parsed = parse(inspect.cleandoc(doc))
    except Exception as exc:  # noqa: BLE001
        return [f"{where}: numpydoc cannot parse it ({exc})"]
    out = []
    init = cls.__dict__.get("__init__")
    if is_record(cls):
        names = [f.name for f in dataclasses.fields(cls) if f.init] if dataclasses.is_dataclass(cls) \
            else list(cls._fields)
        listed = documented_names(parsed["Parameters"]) | documented_names(parsed["Attributes"])
    elif inspect.isfunction(init):
        names = parameter_names(init, skip_first=True)
        listed = documented_names(parsed["Parameters"])
    else:
        names, listed = [], set()
    missing = [n for n in names if n not in listed]
    if missing:
        out.append(f"{where}: Parameters (or Attributes) does not name {missing}")
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, property):
            if not (member.__doc__ or "").strip():
                out.append(f"{where}.{name}: no docstring")
        elif isinstance(member, staticmethod):
            out += function_problems(f"{where}.{name}", member.__func__)
        elif isinstance(member, classmethod):
            out += function_problems(f"{where}.{name}", member.__func__, skip_first=True)
        elif inspect.isfunction(member):
            out += function_problems(f"{where}.{name}", member, skip_first=True)
    return out


def module_problems(name: str) -> list[str]:
    """What the public functions and classes of one module lack."""
    module = importlib.import_module(name)
    out = []
    if not (module.__doc__ or "").strip():
        out.append(f"{name}: no module docstring")
    for attr, obj in vars(module).items():
        if attr.startswith("_") or getattr(obj, "__module__", None) != name:
            continue
        if inspect.isclass(obj):
            out += class_problems(f"{name}.{attr}", obj)
        elif inspect.isfunction(obj):
            out += function_problems(f"{name}.{attr}", obj)
    return out


def test_every_module_file_of_drgmm_core_is_checked():
    """No module is left out: every .py file under drgmm_core is one of the parametrized modules (a folder without
    __init__.py would be skipped by pkgutil)."""
    from pathlib import Path

    root = Path(drgmm_core.__file__).parent
    files = {".".join(("drgmm_core", *p.relative_to(root).with_suffix("").parts)).removesuffix(".__init__")
             for p in root.rglob("*.py")}
    assert files - set(core_modules()) == set()


@pytest.mark.parametrize("name", core_modules())
def test_public_api_has_numpydoc(name):
    problems = module_problems(name)
    assert problems == [], "\n".join(problems)


def test_checker_finds_what_is_missing():
    """The checker itself: each kind of gap is reported, a complete docstring is not."""

    def bare(x, y):
        return x + y

    def partial(x, y) -> int:
        """Sum.

        Parameters
        ----------
        x : int
            One.
        """
        return x + y

    def complete(x, *args, k=1) -> int:
        """Sum.

        Parameters
        ----------
        x, k : int
            Terms.
        *args : int
            More terms.

        Returns
        -------
        int
            The sum.
        """
        return x + k + sum(args)

    def procedure(x):
        """Nothing back.

        Parameters
        ----------
        x : list
            Cleared.
        """
        x.clear()

    @dataclasses.dataclass
    class Rec:
        """A record.

        Attributes
        ----------
        a : int
            The a.
        """

        a: int
        b: int = 0

    class Plain:
        """No parameters section."""

        def __init__(self, q):
            self.q = q

        def method(self, z) -> int:
            """Method without sections."""
            return z

    assert function_problems("bare", bare) == ["bare: no docstring"]
    assert function_problems("partial", partial) == ["partial: Parameters does not name ['y']",
                                                     "partial: no Returns section"]
    assert function_problems("complete", complete) == []
    assert function_problems("procedure", procedure) == []
    assert class_problems("Rec", Rec) == ["Rec: Parameters (or Attributes) does not name ['b']"]
    assert class_problems("Plain", Plain) == ["Plain: Parameters (or Attributes) does not name ['q']",
                                              "Plain.method: Parameters does not name ['z']",
                                              "Plain.method: no Returns section"]
