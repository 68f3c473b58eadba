# How far one joint may stray from its desired state: a bound on the position,
# velocity and acceleration errors (a trajectory controller aborts the goal when
# a bound is exceeded).
#
# Two values mean something special: 0 = not given (the controller's default
# stays in force), -1 = no bound at all (the default is removed as well).
#
# A venv-only copy of control_msgs 5.x (ROS 2 Jazzy): fields identical, comments
# our own.

# The joint the bounds are for.
string name
float64 position  # radians for a revolute joint, meters for a prismatic one
float64 velocity  # rad/s or m/s
float64 acceleration  # rad/s^2 or m/s^2
