"""Settings declared once: each knob's name, type, default, allowed values and description in one table per concept.

A settings dataclass declares its fields with :func:`setting` and is decorated by :func:`settings_class`: the
fields' metadata form its :class:`SettingsTable` (``cls.TABLE``), which validates every instance once (one
:class:`~drgmm_core.errors.DrgmmInputError` line naming the key, the value and what is allowed), writes the
class's numpydoc "Parameters" section, and is what the ROS parameters, their descriptors, the params yaml files,
the command-line options and docs/ are derived from (``drgmm_ros.node_utils.declare_table``,
``drgmm_ros.params_yaml``). A table can also be written directly from :class:`Setting` rows (the ROS-only
parameters of a node). The model is scikit-learn's ``_parameter_constraints`` and ros2_control's
generate_parameter_library: the declaration is data, the checks, descriptors and files are generated.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import textwrap
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from .errors import DrgmmInputError

#: the key of a setting's declaration in a dataclass field's metadata
METADATA_KEY = "drgmm_setting"
#: interval closures (scikit-learn's ``Interval.closed``)
CLOSURES = ("both", "left", "right", "neither")
_TYPES = (bool, int, float, str)

#: a rule across settings: the values (all of a table's names) -> a one-line complaint, or None when they agree
Rule = Callable[[Mapping[str, Any]], "str | None"]


def _number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else repr(value) if isinstance(value, str) else str(value)


@dataclass(frozen=True)
class Setting:
    """One knob: what it is called, holds and means.

    Parameters
    ----------
    name : str
        The one name of the knob: dataclass field, ROS parameter, yaml key and command-line option (``--name``;
        a dotted name is a nested ROS parameter, e.g. ``path_tolerance.position``).
    type : {bool, int, float, str}
        The type of the value (of each item when ``array``).
    default : Any
        The default value (a tuple when ``array``).
    description : str
        One or a few sentences: what the knob does.
    range : (float, float), optional
        Allowed numbers, closed as ``closed`` says.
    choices : tuple, optional
        Allowed values.
    unit : str
        Unit of a number ("s", "m", "rad"...), "" for none.
    read_only : bool
        Fixed once a node started (a ROS parameter's ``read_only``).
    array : bool
        A list of ``type`` values (joint names, a configuration).
    per_joint : bool
        A number, or a list of numbers, one per joint (each in ``range``).
    closed : {"both", "left", "right", "neither"}
        Which ends of ``range`` are allowed.
    convert : callable, optional
        Applied to a value before the checks (e.g. ROS's boolean false for the choice "off"); may raise
        DrgmmInputError or ValueError.
    dynamic_typing : bool
        The ROS parameter takes values of several types (with ``convert``).
    """

    name: str
    type: type
    default: Any
    description: str
    range: tuple[float, float] | None = None
    choices: tuple[Any, ...] | None = None
    unit: str = ""
    read_only: bool = False
    array: bool = False
    per_joint: bool = False
    closed: str = "both"
    convert: Callable[[Any], Any] | None = None
    dynamic_typing: bool = False

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise TypeError(f"setting {self.name}: type must be one of bool, int, float, str, got {self.type!r}")
        if self.closed not in CLOSURES:
            raise TypeError(f"setting {self.name}: closed must be one of {CLOSURES}")
        if self.choices is not None:
            object.__setattr__(self, "choices", tuple(self.choices))
        object.__setattr__(self, "default", self.check(self.default))

    # ------------------------------------------------------------------ what is allowed
    def allowed(self) -> str:
        """What values are allowed, in words: "[0, 1]", "(0, 1]", "one of: a, b", "true or false", "".

        Returns
        -------
        str
        """
        if self.choices is not None:
            return "one of: " + ", ".join(str(c) for c in self.choices)
        if self.range is not None:
            lo, hi = self.range
            left = "[" if self.closed in ("both", "left") else "("
            right = "]" if self.closed in ("both", "right") else ")"
            return f"{left}{_fmt(lo)}, {_fmt(hi)}{right}"
        if self.type is bool and not self.array:
            return "true or false"
        return ""

    def summary(self) -> str:
        """The description with the unit, what is allowed and read-only: a ROS parameter's description and the
        comment of its yaml key.

        Returns
        -------
        str
        """
        text = self.description
        if self.choices is not None:
            text += f" One of: {', '.join(str(c) for c in self.choices)}."
        elif self.range is not None:
            text += f" Range {self.allowed()}{' ' + self.unit if self.unit else ''}."
        elif self.unit:
            text += f" Unit: {self.unit}."
        if self.per_joint:
            text += " One value, or one per joint."
        return text + (" Read-only." if self.read_only else "")

    # ------------------------------------------------------------------ the check
    def _fail(self, value: Any, why: str) -> DrgmmInputError:
        if why.startswith("is "):
            return DrgmmInputError(f"{self.name}={value!r} {why}")
        return DrgmmInputError(f"{self.name} {why}, got {value!r}")

    def _in_range(self, v: float) -> bool:
        lo, hi = self.range
        lo_ok = v >= lo if self.closed in ("both", "left") else v > lo
        hi_ok = v <= hi if self.closed in ("both", "right") else v < hi
        return lo_ok and hi_ok

    def _scalar(self, value: Any, shown: Any) -> Any:
        t = self.type
        if t is bool:
            if not isinstance(value, (bool, np.bool_)):
                raise self._fail(shown, "must be true or false")
            value = bool(value)
        elif t is str:
            if not isinstance(value, str):
                raise self._fail(shown, "must be a string")
        else:
            if not _number(value):
                raise self._fail(shown, "must be a number" if t is float else "must be an integer")
            if not math.isfinite(float(value)):
                raise self._fail(shown, "must be finite")
            if t is int:
                if int(value) != value:
                    raise self._fail(shown, "must be an integer")
                value = int(value)
            else:
                value = float(value)
            if self.range is not None and not self._in_range(value):
                raise self._fail(shown, f"is outside {self.allowed()}")
        if self.choices is not None and value not in self.choices:
            raise self._fail(shown, f"must be {self.allowed()}")
        return value

    def check(self, value: Any) -> Any:
        """The value, checked and coerced (int, float, a tuple for a list).

        Parameters
        ----------
        value : Any

        Returns
        -------
        Any

        Raises
        ------
        DrgmmInputError
            One line: ``name=value`` and what is allowed.
        """
        shown = value
        if self.convert is not None:
            try:
                value = self.convert(value)
            except (DrgmmInputError, ValueError, TypeError) as exc:
                if str(exc).startswith(self.name):  # it names the setting already
                    raise DrgmmInputError(str(exc)) from None
                raise self._fail(shown, f"is refused: {exc}") from None
        is_list = isinstance(value, (list, tuple, np.ndarray))
        if self.array or (self.per_joint and is_list):
            if not is_list:
                raise self._fail(shown, "must be a list")
            if self.per_joint and len(value) == 0:
                raise DrgmmInputError(f"{self.name} needs one value or one per joint, got none")
            return tuple(self._scalar(v, shown) for v in value)
        return self._scalar(value, shown)


def requires(name: str, value: Any, other: str, other_value: Any) -> Rule:
    """A rule: ``name`` = ``value`` is allowed only with ``other`` = ``other_value``.

    Parameters
    ----------
    name : str
    value : Any
    other : str
    other_value : Any

    Returns
    -------
    Rule
    """

    def rule(values: Mapping[str, Any]) -> str | None:
        if values.get(name) == value and values.get(other) != other_value:
            return f"{name}={value!r} needs {other}={other_value!r}, got {other}={values.get(other)!r}"
        return None

    rule.__doc__ = f"{name}={value!r} needs {other}={other_value!r}."
    return rule


class SettingsTable:
    """The settings of one concept, in order, with the rules across them.

    Parameters
    ----------
    concept : str
        What they set (for messages and docs), e.g. "IKSettings" or "policy_node".
    settings : sequence of Setting
    rules : sequence of Rule
        Checks across settings, run by :meth:`check` on complete values.
    """

    def __init__(self, concept: str, settings: Sequence[Setting], rules: Sequence[Rule] = ()) -> None:
        self.concept = concept
        self._by_name = {s.name: s for s in settings}
        if len(self._by_name) != len(settings):
            raise TypeError(f"{concept}: a setting is declared twice")
        self.rules = tuple(rules)

    def __iter__(self) -> Iterator[Setting]:
        return iter(self._by_name.values())

    def __len__(self) -> int:
        return len(self._by_name)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Setting:
        return self._by_name[name]

    def __repr__(self) -> str:
        return f"SettingsTable({self.concept!r}, {list(self._by_name)})"

    @property
    def names(self) -> tuple[str, ...]:
        """The settings' names, in order."""
        return tuple(self._by_name)

    def defaults(self) -> dict[str, Any]:
        """Every setting's default.

        Returns
        -------
        dict of str to Any
        """
        return {s.name: s.default for s in self}

    def select(self, names: Sequence[str], concept: str | None = None) -> "SettingsTable":
        """A table of some of these settings (the rules whose settings are all kept stay).

        Parameters
        ----------
        names : sequence of str
        concept : str, optional
            Default: this table's.

        Returns
        -------
        SettingsTable
        """
        missing = [n for n in names if n not in self]
        if missing:
            raise KeyError(f"{self.concept} has no settings {missing}")
        return SettingsTable(concept or self.concept, [self[n] for n in names], self.rules)

    def read_only(self) -> "SettingsTable":
        """The same settings, each read-only (a node that fixes them at start-up).

        Returns
        -------
        SettingsTable
        """
        return SettingsTable(self.concept, [dataclasses.replace(s, read_only=True) for s in self], self.rules)

    def __add__(self, other: "SettingsTable") -> "SettingsTable":
        return SettingsTable(self.concept, [*self, *other], self.rules + other.rules)

    def check_value(self, name: str, value: Any) -> Any:
        """One value, checked and coerced (:meth:`Setting.check`).

        Parameters
        ----------
        name : str
        value : Any

        Returns
        -------
        Any

        Raises
        ------
        DrgmmInputError
            An unknown name, or a value not allowed.
        """
        if name not in self._by_name:
            raise DrgmmInputError(f"unknown setting {name!r} of {self.concept} (one of: {', '.join(self.names)})")
        return self._by_name[name].check(value)

    def check(self, values: Mapping[str, Any], partial: bool = False) -> dict[str, Any]:
        """Values checked and coerced: complete (the defaults fill in what is not given) and agreeing with the
        rules, or only the ones given (``partial``: the rules are not run).

        Parameters
        ----------
        values : mapping of str to Any
        partial : bool

        Returns
        -------
        dict of str to Any

        Raises
        ------
        DrgmmInputError
            The first unknown name, value not allowed or rule broken, in one line.
        """
        out = {name: self.check_value(name, v) for name, v in values.items()}
        if partial:
            return out
        out = {**self.defaults(), **out}
        self.check_rules(out)
        return out

    def check_rules(self, values: Mapping[str, Any]) -> None:
        """Run the rules on complete values.

        Parameters
        ----------
        values : mapping of str to Any

        Raises
        ------
        DrgmmInputError
            The first rule broken.
        """
        for rule in self.rules:
            why = rule(values)
            if why:
                raise DrgmmInputError(why)


# ============================================================================ settings dataclasses
def setting(default: Any, description: str, *, range: tuple[float, float] | None = None,
            choices: Sequence[Any] | None = None, unit: str = "", read_only: bool = False, array: bool = False,
            per_joint: bool = False, closed: str = "both", type: type | None = None,
            convert: Callable[[Any], Any] | None = None) -> Any:
    """A field of a :func:`settings_class` dataclass, declared once (the :class:`Setting` arguments; ``type``
    defaults to the default's, the first item's for a list).

    Parameters
    ----------
    default : Any
    description : str
    range : (float, float), optional
    choices : sequence, optional
    unit : str
    read_only : bool
    array : bool
    per_joint : bool
    closed : str
    type : type, optional
    convert : callable, optional

    Returns
    -------
    dataclasses.Field
    """
    if type is None:
        sample = default[0] if array and len(default) else default
        type = next((t for t in _TYPES if isinstance(sample, t)), float)
    if array:
        default = tuple(default)
    meta = dict(type=type, default=default, description=description, range=range,
                choices=None if choices is None else tuple(choices), unit=unit, read_only=read_only, array=array,
                per_joint=per_joint, closed=closed, convert=convert)
    return dataclasses.field(default=default, metadata={METADATA_KEY: meta})


def shared(cls: type, name: str, **changes: Any) -> Any:
    """A field that is another settings class's setting (the same declaration, e.g. the policy's IK knobs).

    Parameters
    ----------
    cls : type
        A :func:`settings_class` dataclass.
    name : str
        Its setting.
    **changes : Any
        Arguments of :func:`setting` that differ (e.g. another default).

    Returns
    -------
    dataclasses.Field
    """
    s = cls.TABLE[name]
    kw = dict(type=s.type, description=s.description, range=s.range, choices=s.choices, unit=s.unit,
              read_only=s.read_only, array=s.array, per_joint=s.per_joint, closed=s.closed, convert=s.convert)
    kw.update(changes)
    return setting(kw.pop("default", s.default), kw.pop("description"), **kw)


def table_from_fields(cls: type, rules: Sequence[Rule] = ()) -> SettingsTable:
    """The table of a dataclass whose fields are declared with :func:`setting` (other fields are left out).

    Parameters
    ----------
    cls : type
    rules : sequence of Rule

    Returns
    -------
    SettingsTable
    """
    rows = [Setting(name=f.name, **f.metadata[METADATA_KEY]) for f in dataclasses.fields(cls)
            if METADATA_KEY in f.metadata]
    return SettingsTable(cls.__name__, rows, rules)


def parameters_section(table: SettingsTable) -> str:
    """A numpydoc "Parameters" section of a table's settings.

    Parameters
    ----------
    table : SettingsTable

    Returns
    -------
    str
    """
    lines = ["Parameters", "----------"]
    for s in table:
        if s.choices is not None:
            kind = "{" + ", ".join(repr(c) for c in s.choices) + "}"
        else:
            kind = s.type.__name__ + (" or tuple of " + s.type.__name__ if s.per_joint else "")
            kind = f"tuple of {s.type.__name__}" if s.array else kind
        lines.append(f"{s.name} : {kind}")
        lines += textwrap.wrap(s.summary() + f" Default {_fmt(s.default)}.", 110, initial_indent="    ",
                               subsequent_indent="    ")
    return "\n".join(lines)


def settings_class(cls: type | None = None, *, rules: Sequence[Rule] = ()) -> Any:
    """Decorator: a frozen dataclass whose :func:`setting` fields form ``cls.TABLE``, checked (and coerced) when
    an instance is made, then the class's own ``__post_init__``; its docstring gets the Parameters section.

    Parameters
    ----------
    cls : type
    rules : sequence of Rule
        Checks across the settings.

    Returns
    -------
    type
    """

    def wrap(klass: type) -> type:
        own = klass.__dict__.get("__post_init__")

        def __post_init__(self) -> None:
            table = type(self).TABLE
            values = table.check({name: getattr(self, name) for name in table.names})
            for name, value in values.items():
                object.__setattr__(self, name, value)
            if own is not None:
                own(self)

        klass.__post_init__ = __post_init__
        klass = dataclass(frozen=True)(klass)
        klass.TABLE = table_from_fields(klass, rules)
        doc = inspect.cleandoc(klass.__dict__.get("__doc__") or "")
        if "Parameters\n" not in doc:
            parts = doc.split("\n\n", 1)
            klass.__doc__ = "\n\n".join([parts[0], parameters_section(klass.TABLE)] + parts[1:])
        return klass

    return wrap if cls is None else wrap(cls)


# ============================================================================ command-line options
def _parse_bool(text: str) -> bool:
    low = str(text).strip().lower()
    if low in ("true", "1", "yes", "on"):
        return True
    if low in ("false", "0", "no", "off"):
        return False
    raise ValueError(f"not true or false: {text!r}")


def add_arguments(parser: Any, table: SettingsTable, names: Sequence[str] | None = None,
                  defaults: Mapping[str, Any] | None = None) -> None:
    """Options ``--<name>`` of an argparse parser for a table's settings (or the ``names`` of them; the shell's
    spelling ``--max-iter`` of ``--max_iter`` is accepted too): type, choices, help and default from the table
    (``defaults`` overrides a default; None there: the option is left out of the namespace unless given). The
    parser checks types and choices; :meth:`SettingsTable.check` the rest.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    table : SettingsTable
    names : sequence of str, optional
    defaults : mapping of str to Any, optional
    """
    import argparse

    for s in (table if names is None else table.select(names)):
        kw: dict[str, Any] = {"help": s.summary().replace("%", "%%")}
        kw["type"] = _parse_bool if s.type is bool else s.type
        if s.choices is not None:
            kw["choices"] = s.choices
        if s.array or s.per_joint:
            kw["nargs"] = "+"
        default = (defaults or {}).get(s.name, s.default)
        kw["default"] = argparse.SUPPRESS if default is None else default
        if default is not None:
            kw["help"] += " Default: %(default)s."
        spellings = [f"--{s.name}"] + ([f"--{s.name.replace('_', '-')}"] if "_" in s.name else [])
        parser.add_argument(*spellings, dest=s.name, **kw)


# ============================================================================ derived text
def yaml_value(value: Any) -> str:
    """A value as a params yaml file writes it (floats in plain decimal: YAML 1.1 reads ``1e-06`` as a string).

    Parameters
    ----------
    value : Any

    Returns
    -------
    str
    """
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        text = repr(value + 0.0)  # + 0.0: no -0.0
        if "e" in text or "E" in text:
            text = np.format_float_positional(value, trim="0")
        return text if ("." in text or "inf" in text or "nan" in text) else text + ".0"
    return str(value)


def params_yaml(node: str, tables: Sequence[SettingsTable], header: str = "", width: int = 118) -> str:
    """A node's params file: ``/**/<node>`` (or ``node`` itself when it starts with ``/``), ``ros__parameters``,
    every setting with its :meth:`Setting.summary` as the comment above it, at its default; dotted names nested.

    Parameters
    ----------
    node : str
        The node's name, or a full key such as ``/**/*``.
    tables : sequence of SettingsTable
    header : str
        Comment lines at the top of the file (without ``#``).
    width : int
        Wrap width of the comments.

    Returns
    -------
    str
    """
    out = [("# " + line).rstrip() for line in header.strip("\n").splitlines()] if header else []
    out.append(f"{node if node.startswith('/') else '/**/' + node}:")
    out.append("  ros__parameters:")
    opened: list[str] = []
    for s in (s for t in tables for s in t):
        *path, leaf = s.name.split(".")
        common = 0
        while common < min(len(path), len(opened)) and path[common] == opened[common]:
            common += 1
        opened = opened[:common]
        for part in path[common:]:
            out.append("    " + "  " * len(opened) + f"{part}:")
            opened.append(part)
        indent = "    " + "  " * len(opened)
        out += textwrap.wrap(s.summary(), width, initial_indent=indent + "# ", subsequent_indent=indent + "# ")
        line = f"{indent}{leaf}: {yaml_value(s.default)}"
        if len(line) > width and isinstance(s.default, tuple):  # a long list: one flow sequence over lines
            lead = f"{indent}{leaf}: ["
            items = [yaml_value(v) for v in s.default]
            line = "\n".join(textwrap.wrap(", ".join(items) + "]", width, initial_indent=lead,
                                            subsequent_indent=" " * len(lead), break_long_words=False,
                                            break_on_hyphens=False))
        out.append(line)
    return "\n".join(out) + "\n"


def settings_markdown(table: SettingsTable) -> str:
    """A Markdown table of the settings: name, type, default, allowed values, description.

    Parameters
    ----------
    table : SettingsTable

    Returns
    -------
    str
    """
    rows = ["| name | type | default | allowed | description |", "|---|---|---|---|---|"]
    for s in table:
        kind = ("list of " if s.array else "") + s.type.__name__ + (" (per joint)" if s.per_joint else "")
        desc = s.description + (f" ({s.unit})" if s.unit else "") + (" Read-only." if s.read_only else "")
        cells = [f"`{s.name}`", kind, f"`{yaml_value(s.default)}`", s.allowed(), desc]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"
