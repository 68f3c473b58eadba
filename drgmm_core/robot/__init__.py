"""The robot side (Pinocchio, OpenCV; no task, no experiment): kinematics and the one IK, the on-robot policy,
the learner's bookkeeping, the QR-tag vision. Import the modules themselves (``drgmm_core.robot.policy``): this
package imports nothing, so that ``drgmm_core.model`` users never load Pinocchio or OpenCV."""
