"""The nodes of the feeding bringup and the params files each reads: the one list that drgmm_bringup's
``feeding.launch.py``, ``drgmm demo`` and ``drgmm teach-sim`` start their nodes from.

``robot.yaml`` (the robot and its tool) comes first for the nodes that plan or score the tool, so that the planner
and the scorer share one tool definition; then each node's own file. Plain data: the launch file imports it from the
installed drgmm_ros package, without rclpy.

Importing this module changes nothing global.
"""

from __future__ import annotations

from dataclasses import dataclass

#: the robot and its tool, shared by the nodes that plan or score it
ROBOT_FILE = "robot.yaml"


@dataclass(frozen=True)
class BringupNode:
    """A node of the bringup: its drgmm_ros ``executable`` (also its node name), the ``params_files`` it is started
    with in that order (names in drgmm_bringup's config folder), whether it is a ``simulator`` (started only with a
    simulated scene and arm), and whether it takes the start model (``uses_model``: its ``model_path``)."""

    executable: str
    params_files: tuple[str, ...]
    simulator: bool = False
    uses_model: bool = False

    @property
    def name(self) -> str:
        """The short name (``policy`` for policy_node): the demo's process and log name."""
        return self.executable.removesuffix("_node")

    @property
    def params_names(self) -> tuple[str, ...]:
        """The params files without their ``.yaml`` (:func:`drgmm_ros.resources.params_file` names)."""
        return tuple(f.removesuffix(".yaml") for f in self.params_files)


#: the feeding task's nodes, in their start order
NODES = (
    BringupNode("perception_node", ("perception.yaml",)),
    BringupNode("policy_node", (ROBOT_FILE, "policy.yaml"), uses_model=True),
    BringupNode("learner_node", ("learner.yaml",), uses_model=True),
    BringupNode("camera_sim_node", ("camera_sim.yaml",), simulator=True),
    BringupNode("executor_sim_node", (ROBOT_FILE, "executor_sim.yaml"), simulator=True),
)
#: the teaching nodes of ``drgmm teach-sim`` (the camera and perception of :data:`NODES`, and teach_node)
TEACH_NODES = (
    NODES[3],
    NODES[0],
    BringupNode("teach_node", (ROBOT_FILE, "teach.yaml")),
)
#: the node that makes the contexts from a task's TF frames and pose topics, in perception_node's place
#: (feeding.launch.py's ``context_source:=poses``)
CONTEXT_NODE = BringupNode("context_node", ("context.yaml",))


def node(executable: str) -> BringupNode:
    """The bringup entry of ``executable`` (``policy_node``); KeyError naming the known ones."""
    for n in (*NODES, *TEACH_NODES, CONTEXT_NODE):
        if n.executable == executable:
            return n
    known = ", ".join(n.executable for n in (*NODES, TEACH_NODES[-1], CONTEXT_NODE))
    raise KeyError(f"{executable!r} is not a bringup node ({known})")
