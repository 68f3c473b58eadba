"""The tasks' worlds: the feeding world in one place (scene, context layout, food codes, plate and head geometry,
the tool, the reward and its metrics) and the peg-in-hole task. No experiment runner here."""
