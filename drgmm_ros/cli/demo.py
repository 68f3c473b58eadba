"""``drgmm demo``: the feeding loop with learning, every node its own process (:mod:`drgmm_ros.demo`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from drgmm_core.errors import DrgmmInputError

from .common import CliError


def add_parser(d: argparse.ArgumentParser) -> None:
    d.add_argument("--episodes", type=int, default=30, help="feeding episodes (one context each)")
    d.add_argument("--out", default="build/demo", help="folder of the learning curve, summary and node logs")
    d.add_argument("--batch-size", type=int, default=10, help="rewarded rollouts per model update")
    d.add_argument("--seed", type=int, default=0, help="seed of the scenes and of the policy's samples")
    d.add_argument("--model", default=None, help="start model: a shipped model's name or a model file (default: "
                   "drgmm_ros.demo.START_MODEL, feeding_mistaught, taught with a 4 cm error that the learner "
                   "removes)")
    d.set_defaults(func=cmd_demo)


def cmd_demo(a: argparse.Namespace) -> None:
    from .. import env
    from ..demo import START_MODEL, run_demo

    if a.episodes < 1:
        raise CliError("--episodes must be >= 1")
    env.configure()  # the demo's own simulated world: loopback where the user set nothing, on every install
    try:
        res = run_demo(a.episodes, Path(a.out), a.batch_size, a.seed, model=a.model or START_MODEL)
    except DrgmmInputError as exc:
        raise CliError(str(exc)) from None
    print(res["text"])
