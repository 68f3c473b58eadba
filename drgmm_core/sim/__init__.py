"""The simulators behind the sim nodes, ROS-free: :mod:`.jtc` (the simulated ros2_control arm: Jazzy's
joint_trajectory_controller on a position-controlled arm), :mod:`.recording` (that arm recording the motions it
executes), :mod:`.pacing` (the steps the wall clock owes a simulation at a real-time factor), :mod:`.executor`
(scores each executed motion in the ground-truth scene its rollout was planned for), :mod:`.camera` (the
simulated camera's episodes and frames), :mod:`.task_scene` and :mod:`.teacher` (the scene and the simulated teacher
of a task file's ``scene`` and ``teach`` sections).

The names below are imported on first use, so that ``drgmm_core.sim.jtc`` (numpy only) can be imported without the
robot model (pinocchio) and the task loader the executor and the camera import.
"""

from importlib import import_module

_EXPORTS = {
    "CameraSimulator": "camera", "Episode": "camera", "NoiseBank": "camera", "SceneLook": "camera",
    "varied_camera": "camera", "varied_look": "camera",
    "ExecutorSettings": "executor", "Outcome": "executor", "SceneHistory": "executor", "SimExecutor": "executor",
    "Truth": "executor", "trajectory_key": "executor",
    "ControllerSettings": "jtc.parameters", "SimulatedJointTrajectoryController": "jtc.controller",
    "Execution": "recording", "RecordingArm": "recording", "Pacer": "pacing",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
