"""Task files the tests share."""

#: a task file that runs in the simulators: a tagged box whose place and height vary, taught and scored by its
#: target 10 cm out of the box tag's face (docs/tasks.md, "A task in simulation")
REACH_BOX = """
task: reach_box
description: Bring the tool 10 cm above a tagged box whose place and height vary.
tags:
  box: {size: 0.06}
scene:
  box: {x: [0.45, 0.60], y: [-0.12, 0.12], z: [0.02, 0.12]}
context:
  - {name: box_x, tag: box, quantity: x}
  - {name: box_y, tag: box, quantity: y}
  - {name: box_z, tag: box, quantity: z}
teach:
  target: {tag: box, offset: [0.0, 0.0, 0.10]}
  approach: [0.0, 0.0, 0.08]
  duration: [4.0, 6.0]
  noise: 0.003
reward: drgmm_core.sim.scoring:reach_reward
"""
