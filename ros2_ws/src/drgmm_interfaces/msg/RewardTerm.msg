# One term of a rollout's reward, and the part of the trajectory it was measured
# on (for credit by terms: the learner moves only that part of the motion).
# The term's name (the same in every rollout of a task), e.g. "mouth".
string name
# Its share of the reward (a reward's terms sum to its reward).
float64 value
# The interval it was measured on, seconds from the trajectory's first point;
# start == end: one instant; end = inf (.inf in YAML): to the end.
float64 start
float64 end
# What it depends on: "position" (the tool position, DoFs x, y, z) or "pose"
# (every DoF of the motion).
string feature
