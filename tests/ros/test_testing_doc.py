"""docs/testing.md names the suite's helpers: every one it names exists, so that the page cannot send a new engineer
to a helper that was renamed or removed."""

from __future__ import annotations

import re
from pathlib import Path

import rosutil

from drgmm_ros import action_call, command_calls, participant

DOC = Path(__file__).resolve().parents[2] / "docs" / "testing.md"
OWNERS = {"rosutil": rosutil, "ActionCall": action_call.ActionCall, "Participant": rosutil.Participant,
          "CommandCalls": command_calls.CommandCalls, "drgmm_ros.participant": participant,
          "drgmm_ros.command_calls": command_calls}


def test_every_helper_the_testing_page_names_exists():
    named = re.findall(r"`((?:drgmm_ros\.\w+|rosutil|ActionCall|Participant|CommandCalls)(?:\.\w+)+)`",
                       DOC.read_text())
    assert len(named) >= 10, named
    missing = []
    for dotted in named:
        owner = next(o for o in sorted(OWNERS, key=len, reverse=True) if dotted.startswith(o + "."))
        obj = OWNERS[owner]
        for part in dotted[len(owner) + 1:].split("."):
            obj = getattr(obj, part, None)
        if obj is None:
            missing.append(dotted)
    assert not missing, missing
