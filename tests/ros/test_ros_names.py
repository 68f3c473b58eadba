"""ROS naming conventions of the nodes (issue 8): every topic name relative, so a node started in a namespace
(``--ros-args -r __ns:=/arm1``) creates all its topics under it; the status on the global ``/diagnostics``, named
with the node's fully qualified name. Runs the camera simulator, perception and the policy under /arm1, as one
arm of a multi-arm setup would, and checks the graph from a test participant in the root namespace."""

from __future__ import annotations

import pytest

from rosutil import CONFIG, Participant, start_node, stop_node, subscribe_statuses  # noqa: I001

from std_msgs.msg import Empty  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from drgmm_ros import bringup  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")

NS = "/arm1"
#: the global names a node may use outside its namespace
GLOBAL = {"/diagnostics", "/rosout", "/parameter_events", "/clock", "/tf", "/tf_static"}
#: executable -> params files, as the launch file and the demo start them (drgmm_ros.bringup)
NODES = {n.executable: list(n.params_files) for n in bringup.NODES
         if n.executable in ("camera_sim_node", "perception_node", "policy_node")}


def _endpoints(node, name: str) -> set[str]:
    """Every topic node ``NS/name`` publishes or subscribes (the graph's view of it)."""
    pubs = node.get_publisher_names_and_types_by_node(name, NS)
    subs = node.get_subscriber_names_and_types_by_node(name, NS)
    return {t for t, _ in pubs} | {t for t, _ in subs}


@pytest.fixture(scope="module")
def arm1(tmp_path_factory):
    logs = tmp_path_factory.mktemp("arm1_logs")
    procs = {}
    for exe, files in NODES.items():
        args = [a for f in files for a in ("--params-file", str(CONFIG / f))]
        if exe == "camera_sim_node":
            args += ["-p", "rate:=5.0"]
        procs[exe] = start_node(exe, *args, "-r", f"__ns:={NS}", log=logs / f"{exe}.log")
    try:
        yield procs, logs
    finally:
        codes = {exe: stop_node(p) for exe, p in procs.items()}
        assert set(codes.values()) == {0}, codes


def test_nodes_in_a_namespace_create_every_topic_under_it(arm1):
    procs, logs = arm1
    peer = Participant("names_test")
    try:
        statuses: list = []
        subscribe_statuses(peer.node, statuses)
        trajectories: list = []
        # policy.yaml's act_on_context plan: each context's plan, on the node's own planned_trajectory
        peer.node.create_subscription(JointTrajectory, f"{NS}/policy_node/planned_trajectory", trajectories.append,
                                      10)
        next_episode = peer.node.create_publisher(Empty, f"{NS}/sim/next_episode", 10)

        def running() -> bool:
            dead = {e: (logs / f"{e}.log").read_text()[-2000:] for e, p in procs.items() if p.poll() is not None}
            assert not dead, dead
            camera_seen = any(s[0] == f"{NS}/camera_sim_node" for s in statuses)
            if next_episode.get_subscription_count() > 0 and not camera_seen:
                next_episode.publish(Empty())  # the camera's status comes with each new episode
            # the graph's node list (ros_discovery_info) can lag the nodes' data topics: the endpoints of a node
            # are only queryable once it is listed
            listed = {(n, ns) for n, ns in peer.node.get_node_names_and_namespaces()}
            return (bool(trajectories) and {f"{NS}/{e}" for e in NODES} <= {s[0] for s in statuses}
                    and all((e, NS) in listed for e in NODES))

        # the whole chain runs inside /arm1: image -> perception -> context -> policy -> planned trajectory
        peer.wait(running, "a trajectory of /arm1/policy_node, a status of every /arm1 node and every node listed "
                  "in the graph")
        for exe in NODES:
            outside = {t for t in _endpoints(peer.node, exe) if not t.startswith(NS + "/")} - GLOBAL
            assert not outside, f"{exe} uses {sorted(outside)} outside {NS}"
        seen = {t for t, _ in peer.node.get_topic_names_and_types()}
        assert {f"{NS}/drgmm/context", f"{NS}/camera/image_raw", f"{NS}/camera/camera_info",
                f"{NS}/sim/context_truth", f"{NS}/drgmm/joint_trajectory", f"{NS}/drgmm/rollout",
                f"{NS}/perception_node/detections", "/diagnostics"} <= seen
        assert not {"/drgmm/context", "/camera/image_raw", "/drgmm/joint_trajectory"} & seen
        assert all(s[0].startswith(NS + "/") for s in statuses if s[0].endswith(tuple(NODES)))
    finally:
        peer.close()
