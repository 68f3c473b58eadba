# One rollout of the DR-GMM policy: the context it was sampled for, the
# mixture component and latent it came from, and the resulting trajectory.
string id
builtin_interfaces/Time stamp
float64[] context
string[] context_names
int32 component
float64[] weights
float64[] latent
trajectory_msgs/JointTrajectory trajectory
uint32 model_version
# Index in trajectory.points of the decoded motion's first point (the points
# before it approach from where the arm was; 0: no approach).
uint32 motion_start
