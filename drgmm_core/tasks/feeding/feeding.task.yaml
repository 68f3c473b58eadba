# The feeding task (paper Sec. V-B): a Panda holding a spoon brings soup or apple to a mannequin's mouth.
# Schema: docs/tasks.md. The scene's tags and geometry: drgmm_core/tasks/feeding/tags.py.
task: feeding
description: Feed soup or apple to a mannequin; the context is the two plates, the mouth and the food asked for.
# one QR tag flat at each plate's centre, one upright on the head's forehead; printed codes 8 cm wide
tags:
  soup_plate: {size: 0.08}
  apple_plate: {size: 0.08}
  head: {size: 0.08}
# the food asked for: the perception node's parameter `food`, also set on drgmm/food (std_msgs/String)
choices:
  food:
    codes: {soup: 1, apple: 2}
    default: soup
    topic: drgmm/food
# [soup_x, soup_y, apple_x, apple_y, head_x, head_y, choice] in the robot's base frame; head = the mouth, 0.1 m
# below the head tag's centre (the tag's y axis points up)
context:
  - {name: soup_x, tag: soup_plate, quantity: x}
  - {name: soup_y, tag: soup_plate, quantity: y}
  - {name: apple_x, tag: apple_plate, quantity: x}
  - {name: apple_y, tag: apple_plate, quantity: y}
  - {name: head_x, tag: head, quantity: x, offset: [0.0, -0.1, 0.0]}
  - {name: head_y, tag: head, quantity: y, offset: [0.0, -0.1, 0.0]}
  - {name: choice, choice: food}
model: feeding
robot:
  params: robot.yaml
  tip_frame: panda_hand_tcp
  tool_frame: spoon
reward: drgmm_core.tasks.feeding.reward:feeding_reward
