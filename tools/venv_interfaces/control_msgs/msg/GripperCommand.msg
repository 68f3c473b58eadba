# The target opening of a gripper and its effort limit: a copy, for the drgmm
# venv only, of control_msgs 5.x (Jazzy), same fields and types; comments our own.
float64 position    # target gap (m for a parallel gripper; the finger joint's position)
float64 max_effort  # effort limit (N); the controller's configured max_effort when it holds after a cancel
