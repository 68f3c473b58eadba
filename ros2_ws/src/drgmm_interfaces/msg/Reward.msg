# Scalar reward for the rollout whose id is rollout_id.
#
# header.stamp: when the reward was made (the rollout scored); header.frame_id:
#   empty.
std_msgs/Header header
string rollout_id
float64 reward
# Optional: the reward's terms (they sum to reward); empty: the reward alone.
RewardTerm[] terms
