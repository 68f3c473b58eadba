"""The peg scene through the nodes (issue 20 item 6, part): camera_sim_node ``task:=peg`` draws the board and its
tagged hole, publishes the true [s1, s2] on sim/context_truth; perception_node ``task:=peg`` finds the two tags and
publishes drgmm/context [s1, s2] from the task file, within 0.03 rad of the truth, for each new scene."""

from __future__ import annotations

import os

import rosutil  # noqa: F401,I001  (before rclpy: loopback DDS, this run's domain)
from rosutil import CONFIG, Participant, start_node, stop_node

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Empty

from drgmm_ros.conversions import context as context_conv

RELIABLE = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10,
                      durability=DurabilityPolicy.VOLATILE)
TOL = 0.03  # rad


def test_the_peg_scene_is_seen_as_the_task_file_says(tmp_path):
    sim = start_node("camera_sim_node", "--params-file", str(CONFIG / "camera_sim.yaml"), "-p", "task:=peg",
                     "-p", "seed:=3", "-p", "rate:=8.0", log=tmp_path / "camera_sim.log")
    per = start_node("perception_node", "--params-file", str(CONFIG / "perception.yaml"), "-p", "task:=peg",
                     log=tmp_path / "perception.log")
    peer = Participant(f"peg_scene_test_{os.getpid()}")
    truths: list = []
    contexts: list = []
    try:
        n = peer.node
        n.create_subscription(context_conv.Context, "sim/context_truth",
                              lambda m: truths.append(context_conv.context_from_msg(m, ("s1", "s2")).values), 10)
        n.create_subscription(context_conv.Context, "drgmm/context",
                              lambda m: contexts.append(context_conv.context_from_msg(m, ("s1", "s2")).values),
                              RELIABLE)
        nxt = n.create_publisher(Empty, "sim/next_episode", 10)
        seen = []
        for episode in range(3):
            if episode:
                before = truths[-1]
                nxt.publish(Empty())
                peer.wait(lambda: truths and not np.array_equal(truths[-1], before), "the next scene's truth")
            peer.wait(lambda: truths and contexts and np.max(np.abs(contexts[-1] - truths[-1])) < TOL,
                      f"a perceived peg context within {TOL} rad of scene {episode}'s truth")
            truth = truths[-1]
            assert 0.0 < truth[0] < np.pi
            seen.append(tuple(truth))
        assert len(set(seen)) == 3  # three scenes, each perceived
        assert sim.poll() is None and per.poll() is None
    finally:
        peer.close()
        stop_node(sim)
        stop_node(per)
