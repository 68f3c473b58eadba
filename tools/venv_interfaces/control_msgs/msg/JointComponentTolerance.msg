# JointTolerance for a joint with several degrees of freedom (planar, floating).
# The error of such a joint is not one number, so each tolerance names the part
# of the motion it bounds (component), and a joint may carry several of them.
#
# X_AXIS, Y_AXIS, Z_AXIS: the error along that one axis of the translation;
# TRANSLATION: the Euclidean length of the translation error. These bounds are
# in m, m/s and m/s^2; Z_AXIS applies to floating joints only (a planar joint has
# no z).
# ROTATION: the angle between the desired and the actual orientation
# (quaternions), in rad, rad/s and rad/s^2.
#
# A venv-only copy of control_msgs 5.x (ROS 2 Jazzy): fields and constants
# identical, comments our own.

uint16 X_AXIS=1
uint16 Y_AXIS=2
uint16 Z_AXIS=3
uint16 TRANSLATION=4
uint16 ROTATION=5

string joint_name
uint16 component
float64 position
float64 velocity
float64 acceleration
