"""Message conversions by message family: symmetric ``*_to_msg`` / ``*_from_msg`` pairs over drgmm_core's records,
no node logic.

One module per family, imported on its own, so that a node loads only what it converts (the policy's families load
neither OpenCV nor the simulator): :mod:`.time` (builtin_interfaces), :mod:`.std` (std_msgs String, Empty),
:mod:`.context` (drgmm_interfaces/Context), :mod:`.trajectory` (JointTrajectory, JointState, FollowJointTrajectory),
:mod:`.act` (the policy's Act action), :mod:`.learning` (Rollout, Reward, ModelUpdate, the learner's acks),
:mod:`.geometry` (poses, TF, paths), :mod:`.vision` (Image, CameraInfo, tag markers; loads OpenCV),
:mod:`.diagnostics` (statuses on /diagnostics); :mod:`.interfaces` says whether drgmm_interfaces is built.

Every ``*_from_msg`` validates what it reads and raises :class:`drgmm_core.errors.DrgmmInputError` with one clear
line, so a node can log it and go on.
"""
