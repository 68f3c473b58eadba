# One rollout of the DR-GMM policy: the context it was sampled for, the
# mixture component and latent it came from, and the resulting trajectory.
#
# header.stamp: when the policy made it (its trajectory published, or accepted
#   by the arm's controller); header.frame_id: empty (a rollout is in joint
#   space; the context's positions are in the frame of the Context it came from).
std_msgs/Header header
string id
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
