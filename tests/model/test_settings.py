"""The settings mechanism (drgmm_core.settings): one declaration per knob, one check, the text derived from it."""

from __future__ import annotations

import re

import pytest
import yaml

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.ik import IKSettings
from drgmm_core.robot.policy import IK_SETTINGS, PolicySettings
from drgmm_core.settings import (Setting, SettingsTable, params_yaml, requires, setting, settings_class,
                                 settings_markdown)


@settings_class(rules=[requires("credit", "terms", "scope", "conditional_mean")])
class Example:
    """An example of settings."""

    rate: float = setting(0.5, "A rate.", range=(0.0, 1.0), closed="right", unit="1/s")
    count: int = setting(3, "A count.", range=(1, 10))
    scope: str = setting("joint", "What moves.", choices=("joint", "conditional_mean"))
    credit: str = setting("episode", "How credited.", choices=("episode", "terms"))
    flag: bool = setting(True, "A flag.", read_only=True)
    names: tuple = setting(("a", "b"), "Some names.", array=True)
    per: float = setting(1.0, "Per joint.", range=(0.0, 5.0), per_joint=True)


def test_each_mistake_is_one_line_naming_the_key_the_value_and_what_is_allowed():
    cases = {"rate": (0.0, "rate=0.0 is outside (0, 1]"), "count": (2.5, "count must be an integer, got 2.5"),
             "scope": ("all", "scope must be one of: joint, conditional_mean, got 'all'"),
             "flag": (1, "flag must be true or false, got 1"), "names": ("a", "names must be a list, got 'a'"),
             "per": ((1.0, 9.0), "per=(1.0, 9.0) is outside [0, 5]")}
    for key, (value, message) in cases.items():
        with pytest.raises(DrgmmInputError, match=re.escape(message)) as err:
            Example(**{key: value})
        assert "\n" not in str(err.value)
    with pytest.raises(DrgmmInputError, match="credit='terms' needs scope='conditional_mean', got scope='joint'"):
        Example(credit="terms")
    assert Example(credit="terms", scope="conditional_mean").credit == "terms"
    with pytest.raises(DrgmmInputError, match="unknown setting 'nope' of Example"):
        Example.TABLE.check({"nope": 1})


def test_values_are_coerced_and_the_instance_is_frozen():
    e = Example(rate=1, count=4.0, names=["x"], per=[1, 2])
    assert (type(e.rate), type(e.count), e.names, e.per) == (float, int, ("x",), (1.0, 2.0))
    with pytest.raises(Exception):
        e.rate = 0.2


def test_the_table_is_the_fields_and_writes_the_docstring():
    t = Example.TABLE
    assert t.names == ("rate", "count", "scope", "credit", "flag", "names", "per")
    assert t["rate"] == Setting("rate", float, 0.5, "A rate.", range=(0.0, 1.0), closed="right", unit="1/s")
    assert "rate : float\n    A rate. Range (0, 1] 1/s. Default 0.5." in Example.__doc__
    assert t.defaults()["names"] == ("a", "b")


def test_the_policy_shares_the_ik_declarations():
    for name in IK_SETTINGS:
        assert PolicySettings.TABLE[name] == IKSettings.TABLE[name]
    assert PolicySettings().ik == IKSettings()


def test_yaml_and_markdown_are_derived_from_the_table():
    table = SettingsTable("n", [Setting("a.b", float, 1e-6, "Tiny."), Setting("a.c", int, 2, "Two."),
                                Setting("s", str, "x", "A string.", read_only=True)])
    text = params_yaml("node", [table], header="A header.")
    assert text.splitlines()[:3] == ["# A header.", "/**/node:", "  ros__parameters:"]
    assert "      # Tiny.\n      b: 0.000001\n" in text
    assert "    # A string. Read-only.\n    s: \"x\"\n" in text
    assert yaml.safe_load(text) == {"/**/node": {"ros__parameters": {"a": {"b": 1e-6, "c": 2}, "s": "x"}}}
    md = settings_markdown(table)
    assert "| `a.b` | float | `0.000001` |  | Tiny. |" in md


def test_the_update_options_are_declared_once_and_checked_once():
    from drgmm_core.experiments.learning_demo import LearningSettings
    from drgmm_core.model.drgmm import UpdateSettings
    from drgmm_core.robot.learner import LearnerSettings

    for name in ("forgetting", "epsilon", "reps", "scope", "credit"):
        assert LearnerSettings.TABLE[name] == UpdateSettings.TABLE[name]
        ours = LearningSettings.TABLE[name]
        assert ours.description == UpdateSettings.TABLE[name].description
    for name in ("exploration", "max_draws", "smooth_iterations"):
        assert LearningSettings.TABLE[name] == PolicySettings.TABLE[name]
    assert LearningSettings.TABLE["batch_size"] == LearnerSettings.TABLE["batch_size"]
    for cls in (UpdateSettings, LearnerSettings):
        with pytest.raises(DrgmmInputError, match="credit='terms' needs scope='conditional_mean'"):
            cls(credit="terms")
    with pytest.raises(DrgmmInputError, match=re.escape("forgetting=0.0 is outside (0, 1]")):
        LearnerSettings(forgetting=0.0)


def test_command_line_options_come_from_the_table():
    import argparse

    from drgmm_core.settings import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p, Example.TABLE, defaults={"count": None})
    a = p.parse_args(["--rate", "0.25", "--scope", "conditional_mean", "--flag", "false", "--per", "1", "2"])
    assert (a.rate, a.scope, a.flag, a.per, a.names) == (0.25, "conditional_mean", False, [1.0, 2.0], ("a", "b"))
    assert not hasattr(a, "count")
    assert p.parse_args(["--count", "2"]).count == 2
    from drgmm_core.model.drgmm import UpdateSettings

    u = argparse.ArgumentParser()
    add_arguments(u, UpdateSettings.TABLE)
    assert u.parse_args(["--max-iter", "5"]).max_iter == u.parse_args(["--max_iter", "5"]).max_iter == 5
    assert Example.TABLE.check(vars(a))["per"] == (1.0, 2.0)
    with pytest.raises(SystemExit):
        p.parse_args(["--scope", "all"])
    assert "--rate RATE A rate. Range (0, 1] 1/s. Default: 0.5." in " ".join(p.format_help().split())
