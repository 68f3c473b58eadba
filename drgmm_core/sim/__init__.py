"""The simulators behind the sim nodes, ROS-free: :mod:`.executor` (runs rollouts in the ground-truth scene they were
planned for and scores them) and :mod:`.camera` (the simulated camera's episodes and frames)."""

from .camera import CameraSimulator, Episode, NoiseBank, SceneLook
from .executor import ExecutorSettings, Outcome, SceneHistory, SimExecutor, Truth, trajectory_key

__all__ = ["CameraSimulator", "Episode", "NoiseBank", "SceneLook", "ExecutorSettings", "Outcome", "SceneHistory",
           "SimExecutor", "Truth", "trajectory_key"]
