"""``drgmm demo``: the feeding loop with learning, every node its own process (:mod:`drgmm_ros.demo`); its one
entry point. ``--batch-size`` is the learner's setting (declared in its table), the others are the demo's own."""

from __future__ import annotations

import argparse
from pathlib import Path

from drgmm_core.errors import DrgmmInputError
from drgmm_core.experiments.learning_demo import LearningSettings
from drgmm_core.settings import add_arguments

from .common import TEARDOWN_HUNG, CliError


def add_parser(d: argparse.ArgumentParser) -> None:
    d.add_argument("--episodes", type=int, default=30, help="feeding episodes (one context each)")
    d.add_argument("--out", default="build/demo", help="folder of the learning curve, summary and node logs")
    add_arguments(d, LearningSettings.TABLE, ("batch_size",))
    d.add_argument("--seed", type=int, default=0, help="seed of the scenes and of the policy's samples")
    d.add_argument("--model", default=None, help="start model: a shipped model's name or a model file (default: "
                   "drgmm_ros.demo.START_MODEL, feeding_mistaught, taught with a 4 cm error that the learner "
                   "removes; --task peg: the fit of the simulated teacher's demonstrations)")
    d.add_argument("--task", default="feeding", metavar="NAME|FILE",
                   help="the task: feeding (default), peg (the board with its tagged hole), or a task file with a "
                        "scene section and a reward (docs/tasks.md; its start model --model or the file's model); the policy and the arm use "
                        "its robot file (robot.params, else robot.yaml)")
    d.set_defaults(func=cmd_demo)


def cmd_demo(a: argparse.Namespace) -> None:
    from .. import demo, env

    if a.episodes < 1:
        raise CliError("--episodes must be >= 1")
    try:
        batch_size = LearningSettings.TABLE.check_value("batch_size", a.batch_size)
    except DrgmmInputError as exc:
        raise CliError(f"--batch-size: {exc}") from None
    env.configure()  # the demo's own simulated world: loopback where the user set nothing, on every install
    try:
        res = demo.run_demo(a.episodes, Path(a.out), batch_size, a.seed, model=a.model, task=a.task)
    except DrgmmInputError as exc:
        raise CliError(str(exc)) from None
    finally:
        if demo.TEARDOWN_HUNG.is_set():  # the coordinator's DDS teardown hung: drgmm leaves without waiting for it
            TEARDOWN_HUNG.set()
    print(res["text"])
