# Scalar reward for the rollout whose id is rollout_id.
string rollout_id
float64 reward
builtin_interfaces/Time stamp
# Optional: the reward's terms (they sum to reward); empty: the reward alone.
RewardTerm[] terms
