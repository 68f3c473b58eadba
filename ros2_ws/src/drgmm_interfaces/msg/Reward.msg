# Scalar reward for the rollout whose id is rollout_id.
string rollout_id
float64 reward
builtin_interfaces/Time stamp
