# Peg insertion in a movable hole (paper Sec. V-C): the hole's place on a semicircle about the board's centre and
# the direction the peg must arrive along. Schema: docs/tasks.md; the task itself: drgmm_core/tasks/peg/ (task.py, scene.py, reward.py).
task: peg
description: Insert a peg into a hole whose position on a semicircle and approach angle vary.
# a tag flat at the board's centre (x, y along the board) and one flat on the hole, its x axis along the hole's axis
tags:
  board: {size: 0.08}
  hole: {size: 0.06}
# s1: the angle of the hole's position about the board's centre; s2: the hole axis's direction (its tag's yaw),
# both in the board's frame
context:
  - {name: s1, tag: hole, quantity: angle_about, about: [0.0, 0.0], frame: board}
  - {name: s2, tag: hole, quantity: yaw, frame: board}
# the Panda's model of this task (models/peg_robot.npz: drgmm_core.experiments.shipped); `peg` is the planar one
model: peg_robot
# the Panda holding the peg where feeding holds its spoon: the same robot file and tool (offset and frame)
robot:
  params: robot.yaml
  tip_frame: panda_hand_tcp
  tool_frame: spoon
reward: drgmm_core.tasks.peg.reward:peg_reward
