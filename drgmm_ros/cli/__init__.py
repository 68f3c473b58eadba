"""The ``drgmm`` command: the ROS-free commands of :mod:`drgmm_core.cli` plus the ROS tools.

ROS tools (the venv stand-ins for ``ros2 topic pub|echo``, ``ros2 action send_goal`` and ``ros2 bag record|play``;
bags are rosbag2 bags that ``ros2 bag play`` reads):

    drgmm context pub V1 V2 ... [--once [--plan] | --rate HZ [--times N]] [--names a,b,...] [--frame-id F]
                      [--topic drgmm/context] [--node NAME] [-n NS]
    drgmm context echo [--topic drgmm/context] [--count N] [--timeout S] [--json] [-n NS]
    drgmm act [--context V,...] [--names N,...] [--mode mean|sample] [--dry-run] [--node NAME] [--json] [-n NS]
              [--wait S] [--timeout S]
    drgmm reward ROLLOUT_ID [VALUE] [--term NAME=VALUE[@START[:END]][/FEATURE]]... [--node NAME] [--wait S]
                 [--json] [-n NS]
    drgmm bag record TOPIC... -o BAG [--duration S | --count N] [--storage mcap|sqlite3] [--type [TOPIC=]TYPE]
                     [-n NS]
    drgmm bag play BAG [--rate R] [--topics T...] [--remap FROM:=TO] [--wait S] [--wait-for-subscribers]
                   [--clock [HZ]] [--ack-timeout S] [-n NS]
    drgmm bag info BAG [--json]
    drgmm demo [--episodes 30] [--out build/demo] [--batch-size 10] [--seed S] [--model NAME|FILE]
    drgmm demos from-bag BAG -o DEMOS.npz [--joint-states TOPIC] [--context TOPIC] [--rest-velocity V]
                         [--min-duration S] [--min-rest S] [--skip-returns [RAD]] [--n-steps N] [--label L]
                         [--append] [--urdf PATH]
                         [--tip-frame F] [--tool-offset X Y Z R P YAW] [--joint-names J,...] [--json]
    drgmm teach-sim [--demos 40] [--out build/teach/demos.npz] [--seed S] [--json]

``demos from-bag`` turns a bag recorded while teaching (``sensor_msgs/JointState`` and ``drgmm_interfaces/Context``)
into a demo set (:mod:`drgmm_core.robot.teaching`): one demonstration per motion between rests, each with the latest
context (in the bag's time) before it starts, its poses the forward kinematics of the robot of ``robot.yaml`` (the
policy's: ``--urdf``, ``--tip-frame``, ``--tool-offset``, ``--joint-names`` override it); a bad message is skipped
with a warning. Bringing the arm back to the start between demonstrations is a motion too: pause the recording
meanwhile (a gap in the joint states ends a motion), or ``--skip-returns`` drops the motions that end where the first
one started. ``teach-sim`` is :func:`drgmm_ros.teach_sim.cmd_teach_sim`.

Topic names resolve as a node's do: a relative name (``drgmm/context``, the default) in the tool's namespace
(``--namespace``/``-n``, or ``--ros-args -r __ns:=/arm1``), so ``drgmm context pub ... -n /arm1`` reaches the
policy started with ``__ns:=/arm1`` on ``/arm1/drgmm/context``; an absolute name (``/drgmm/context``) as it is;
``--ros-args -r FROM:=TO`` remaps apply. Bags store the resolved (absolute) names; ``bag play`` publishes them as
recorded (``--remap FROM:=TO`` with TO resolved in the namespace moves a topic elsewhere); before its first message
it waits (up to ``--wait`` s) until its publishers have matched every subscriber the graph shows
(:func:`.bag._wait_matched`), so that the nodes already running get every message, and ``--clock [HZ]`` publishes
``/clock`` with the bag's time (for nodes run with ``use_sim_time``). It plays every message of the selected
topics (:class:`drgmm_ros.bags.Bag`: any rosbag2 bag, Foxy to Jazzy), reliable topics keep-all until each matched
reader has acknowledged; fewer, or unacknowledged, is exit 2 naming how many of how many. ``drgmm act`` sends one
``drgmm_interfaces/action/Act`` goal to ``<node>/act`` (``policy_node/act``, so ``/arm1/policy_node/act`` with
``-n /arm1``): no ``--context`` = the policy's latest context; ``--dry-run`` = plan only; it prints the feedback and
the result and exits 0 when the policy acted, 1 when it answered with no action (or refused the goal, e.g. busy).
``drgmm context pub --once --plan`` prints the policy's answer to the context it published (a policy with
``act_on_context`` plan, the default, plans it and sends nothing to the arm): the plan (points, duration,
component, where the tool's planned path ends) or the no-action reason, found by the context's stamp in the
``<node>`` status (:class:`.context._PlanListener`); it exits 0 when the policy planned (or executed) it, 1 on no
action. ``drgmm reward`` gives ``<node>/submit_reward`` (``learner_node/submit_reward``) one rollout's reward, with
its terms for a learner that credits by terms (:func:`.reward.reward_term_from_spec`); it exits 0 when the learner
journaled it, 1 when the learner refused it (its reason printed).
Anything after ``--ros-args`` goes to ROS (remaps, ``__ns:=``, log levels). Every error: one line on stderr, exit
status 2. rclpy is imported only by the ROS tools, so the model commands run where ROS is not installed. The ROS
tools take the DDS environment as given (the venv's ``drgmm`` fills in loopback first, :mod:`drgmm_ros.venv_entry`);
``drgmm demo`` and ``drgmm teach-sim`` keep the simulated world they start on loopback, on every install
(:func:`drgmm_ros.env.configure` for their own process and its children, where the user set nothing).
:func:`main` sets one BLAS thread for the process (:func:`drgmm_core.threads.configure_blas`).

One module per tool: :mod:`.context`, :mod:`.act`, :mod:`.reward`, :mod:`.bag`, :mod:`.teach` (``demos from-bag``,
``teach-sim``), :mod:`.demo`; :mod:`.common` holds the ROS participant and the argument helpers they share; this
module assembles the parser and runs a command.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from drgmm_core import cli as core

from . import act, bag, context, demo, reward, teach
from .common import (ACTED, DEFAULT_CONTEXT_TOPIC, DEFAULT_POLICY_NODE, NO_ACTION, TEARDOWN_HUNG, CliError,
                     error_line, exit_status, report_error)
from .reward import ACCEPTED, DEFAULT_LEARNER_NODE, REFUSED, reward_term_from_spec
from .teach import DEFAULT_JOINT_STATES_TOPIC

__all__ = ["ACCEPTED", "ACTED", "DEFAULT_CONTEXT_TOPIC", "DEFAULT_JOINT_STATES_TOPIC", "DEFAULT_LEARNER_NODE",
           "DEFAULT_POLICY_NODE", "NO_ACTION", "REFUSED", "ROS_COMMANDS", "CliError", "build_parser", "error_line",
           "main", "reward_term_from_spec"]

ROS_COMMANDS = ("context", "act", "reward", "bag")


# ----------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The parser of the whole ``drgmm`` command: the model commands of :mod:`drgmm_core.cli` and the ROS tools.

    Returns
    -------
    argparse.ArgumentParser
        ``drgmm`` with the subcommands :data:`drgmm_core.cli.COMMANDS` and ``context``, ``bag``, ``demo``.
    """
    p = core.OneLineParser(prog="drgmm", description="DR-GMM of ProMPs: fit, condition, sample, update, inspect; "
                                                     "ROS 2 tools: context pub/echo, bag record/play/info; demo.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=core.OneLineParser)
    core.add_commands(sub)
    context.add_parser(sub.add_parser("context", help="publish or print contexts (drgmm_interfaces/Context) "
                                                      "over ROS 2"))
    act.add_parser(sub.add_parser("act", help="send one Act goal to a policy node and print its feedback and result"))
    reward.add_parser(sub.add_parser("reward", help="give a learner node the reward of one rollout (and its terms) "
                                                    "through its ~/submit_reward service"))
    bag.add_parser(sub.add_parser("bag", help="record, play and inspect rosbag2 bags (mcap or sqlite3, CDR)"))
    demo.add_parser(sub.add_parser("demo", help="the feeding loop with learning: every node its own process over "
                                                "DDS"))
    teach.add_demos_parser(sub.add_parser("demos", help="demo sets from teaching: a bag recorded while teaching -> "
                                                        "a demo set"))
    teach.add_teach_sim_parser(sub.add_parser("teach-sim", help="simulated kinesthetic teaching: camera_sim, "
                                                                "perception, teach_node and a simulated teacher -> "
                                                                "a demo set"))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The ``drgmm`` console script: the model commands go to :func:`drgmm_core.cli.main` (which sets one BLAS
    thread for the process), the ROS tools run here with one BLAS thread too
    (:func:`drgmm_core.threads.configure_blas`), in the DDS environment as given (``.venv/bin/drgmm`` is
    :func:`drgmm_ros.venv_entry.drgmm`: loopback where unset, then this).

    Parameters
    ----------
    argv : sequence of str, optional
        The command line without the program name (default ``sys.argv[1:]``); anything from ``--ros-args`` on goes
        to ROS.

    Returns
    -------
    int
        The exit status: 0 (``drgmm act``: 0 acted, 1 no action), 2 for every error (one line on stderr;
        ``DRGMM_DEBUG=1`` shows the traceback of an unexpected one), 130 on Ctrl-C.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    first = next((t for t in argv if not t.startswith("-")), None)
    if first in core.COMMANDS:
        return core.main(argv)  # exactly as drgmm_core.cli runs them, without importing rclpy
    ros_args: list[str] = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    args = build_parser().parse_args(core.protect_negative_numbers(argv, ("--context",)))
    args.ros_args = ros_args
    code = _run_command(args)
    from ..teardown import TEARDOWN_TIMEOUT_S, exit_deadline, exit_now

    if TEARDOWN_HUNG.is_set():  # the command is done and its output written; the stuck teardown is not waited for
        exit_now(code)
    # the participant is deleted when its context is collected, often in the interpreter's finalisation, with the
    # GIL held: a deadlock there ends the process with the command's status
    exit_deadline(code, TEARDOWN_TIMEOUT_S)
    return code


def _run_command(args: argparse.Namespace) -> int:
    from drgmm_core.threads import configure_blas

    try:
        configure_blas(1)
        status = args.func(args)
    except KeyboardInterrupt:
        return exit_status(KeyboardInterrupt)
    except BrokenPipeError:
        sys.stderr.close()
        return exit_status(BrokenPipeError)
    except Exception as exc:  # noqa: BLE001 - every error of a ROS tool is reported, as one line
        if os.environ.get("DRGMM_DEBUG"):
            raise
        report_error(exc)
        return exit_status(type(exc))
    return int(status or 0)
