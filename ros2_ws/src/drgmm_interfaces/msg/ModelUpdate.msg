# Announces a new model version written to path.
uint32 version
string path
uint32 n_rollouts
float64 mean_reward
builtin_interfaces/Time stamp
