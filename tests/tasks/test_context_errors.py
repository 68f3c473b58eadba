"""drgmm_core.tasks.context_errors: a perceived context's error entry by entry, each in its own unit."""

from __future__ import annotations

import numpy as np
import pytest
from ruamel.yaml import YAML

from drgmm_core.tasks.context_errors import entry_error_summary, entry_errors, entry_units, format_entry_errors
from drgmm_core.tasks.task_file import load_task, parse_task

MIXED = """
task: turned_box
tags:
  box: {size: 0.06}
  table: {size: 0.1}
choices:
  speed: {codes: {slow: 1, fast: 2}}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_yaw, tag: box, quantity: yaw}
  - {name: reach, tag: box, quantity: distance, to: table}
  - {name: bearing, tag: box, quantity: angle_about, about: [0.0, 0.0]}
  - {name: speed, choice: speed}
"""


@pytest.fixture
def task():
    return parse_task(YAML(typ="safe").load(MIXED))


def test_each_entry_has_the_unit_of_its_quantity(task):
    assert entry_units(task) == {"box_x": "m", "box_yaw": "rad", "reach": "m", "bearing": "rad", "speed": ""}
    assert set(entry_units(load_task("peg")).values()) == {"rad"}


def test_an_angles_error_is_wrapped_and_metres_are_not(task):
    # a perceived yaw -3.13 of a true 3.13 is 0.0232 rad off across pi, not 6.26; 6.5 m off stays 6.5 m
    err = entry_errors(task, [0.502 + 6.5, -3.13, 1.0, 0.1, 2.0], [0.500, 3.13, 1.0, 0.1 + 2 * np.pi, 1.0])
    assert err["box_x"] == pytest.approx(6.502) and err["box_yaw"] == pytest.approx(2 * np.pi - 6.26)
    assert err["reach"] == 0.0 and err["bearing"] == pytest.approx(0.0, abs=1e-12) and err["speed"] == 1.0
    with pytest.raises(ValueError, match="2 value"):
        entry_errors(task, [0.0, 0.0], [0.0, 0.0])


def test_the_summary_is_each_entrys_median_and_max_and_prints_with_units(task):
    errors = [dict.fromkeys(entry_units(task), 0.002), dict.fromkeys(entry_units(task), 0.004),
              {**dict.fromkeys(entry_units(task), 0.0), "box_yaw": 0.03}]
    s = entry_error_summary(entry_units(task), errors)
    assert s["box_x"] == {"unit": "m", "max": pytest.approx(0.004), "median": pytest.approx(0.002)}
    assert s["box_yaw"] == {"unit": "rad", "max": pytest.approx(0.03), "median": pytest.approx(0.004)}
    assert entry_error_summary(entry_units(task), [])["reach"] == {"unit": "m", "max": None, "median": None}
    line = format_entry_errors({"box_x": 0.0012, "box_yaw": 0.01, "speed": 0.0}, entry_units(task))
    assert line == "box_x 0.0012 m, box_yaw 0.0100 rad, speed 0.0000"
