# The task context s of a DR-GMM model: the variables (a target position, an
# obstacle size, ...) that the policy conditions the motion on.
#
# header.stamp: when the context was observed (for perception, the stamp of the
#   camera image it was measured in), so that a stale context can be told from a
#   fresh one; header.frame_id: the frame positions are expressed in (the robot's
#   base frame).
std_msgs/Header header

# The name of each entry of values. Empty: the values are in the model's own
# context order. When given, one name per value; the receiver checks them against
# the model's context names (and reorders by them).
string[] names

# The context values.
float64[] values
