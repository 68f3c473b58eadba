# Announces a model version of the learner, with the model itself: the bytes of
# its .npz file, so that a policy on another computer (no shared filesystem)
# loads it. The learner publishes it latched (transient local, depth 1): a
# policy that starts later gets the current version.
#
# header.stamp: when the learner announced it; header.frame_id: empty.
std_msgs/Header header
uint32 version
# Where the learner wrote the file, on the learner's computer: a hint. A policy
# that can read it there and finds the same sha256 may load it from there.
string path
# The rollouts of the update that made this version, and their mean reward
# (0 and 0.0 for a start model).
uint32 n_rollouts
float64 mean_reward
# The file's SHA-256 (64 lowercase hex digits) and its size in bytes; a receiver
# checks both before it uses the file, from data or from path. Empty sha256: not
# given (then only path is used, unchecked).
string sha256
uint64 size
# The file's bytes (a model file is small: tens of kB, well within what DDS
# carries in one message); empty: not sent (path must then be readable by the
# receiver).
uint8[] data
