"""The drgmm node suite for a task: the context's maker -> policy_node -> learner_node, and the simulated camera
and arm (drgmm_ros.bringup: which nodes, with which params files).

    ros2 launch drgmm_bringup drgmm.launch.py                        # feeding, simulated scene and arm
    ros2 launch drgmm_bringup drgmm.launch.py task:=peg              # the peg insertion
    ros2 launch drgmm_bringup drgmm.launch.py namespace:=arm1        # every node under /arm1
    ros2 launch drgmm_bringup drgmm.launch.py rviz:=true             # and RViz (rviz/drgmm.rviz)
    ros2 launch drgmm_bringup drgmm.launch.py use_sim:=false context_source:=poses task:=/path/my.task.yaml \\
        controller_action:=/arm_controller/follow_joint_trajectory   # your own detector's TF frames / poses
    ros2 launch drgmm_bringup drgmm.launch.py use_sim:=false \\
        image_topic:=/camera/color/image_raw camera_info_topic:=/camera/color/camera_info \\
        controller_action:=/panda_arm_controller/follow_joint_trajectory   # a real camera and arm

Arguments:
  task               the task (a shipped name, feeding or peg, or a task file: docs/tasks.md), given to every node
                     (default: empty, each node's params file's: feeding); what it declares (model, tip and tool
                     frames, context names) is the nodes' default and a parameter contradicting it stops the node.
                     Its robot.params is the robot file of the nodes that use the robot (robot.yaml: config_dir's;
                     another path: relative to the task file); a frame of that file contradicting the task's
                     robot section stops the launch with one line naming both
  robot_file         the robot file instead (default: empty, the task's robot.params, else robot.yaml), e.g. a
                     copy of robot.yaml for your own arm (README "Your own arm"); its frames are checked alike
  use_sim            true: also start camera_sim_node and executor_sim_node (default true), and, unless
                     controller_action is given, policy_node gets act_on_context execute: each perceived context
                     moves the simulated arm, one motion at a time; false (a real arm): act_on_context off, so
                     the arm moves only for Act goals with execute true, never for the contexts the camera streams
  controller_action  the arm controller's FollowJointTrajectory action for policy_node (default: empty, the
                     policy's params file decides; "" there = publish on trajectory_topic)
  namespace          namespace of every node (default: none, the root): the nodes' relative topic names resolve
                     in it (namespace:=arm1 -> /arm1/drgmm/context, /arm1/camera/image_raw, /arm1/policy_node);
                     /diagnostics stays global
  model_path         start model of policy_node and learner_node (default: the task's model; without a task
                     share/drgmm_ros/models/feeding.npz)
  config_dir         folder of the params files perception.yaml, policy.yaml, learner.yaml, camera_sim.yaml,
                     executor_sim.yaml, context.yaml and robot.yaml (default: share/drgmm_bringup/config); copy it
                     to edit the parameters. The robot file (robot.yaml, or the task's robot.params) is loaded by
                     policy_node and executor_sim_node before their own file: one tool for the planner and scorer
  context_source     what makes the contexts: camera (perception_node: the task's QR tags in the camera image;
                     the default), poses (context_node: the task's TF frames and PoseStamped topics, from your own
                     detector; needs task) or none (your own node publishes drgmm/context). The simulated camera
                     (camera_sim_node) runs only with camera
  image_topic        camera image topic (default camera/image_raw: relative, in the namespace)
  camera_info_topic  camera intrinsics topic (default camera/camera_info)
  trajectory_topic   where the JointTrajectory goes (default drgmm/joint_trajectory)
  log_level          log level of every node (default info)
  rviz               true: also open rviz2 with rviz_config (default false), in the namespace (the config's topics
                     are relative)
  rviz_config        the RViz configuration (default: share/drgmm_bringup/rviz/drgmm.rviz: robot model, TF, the
                     camera image, the detections and tag markers, the planned tool path)

The topic arguments are remappings applied to every node that uses the topic, so the simulators follow them; a
relative value resolves in the namespace, an absolute one (/camera/color/image_raw) is used as it is.
Each node is started as `ros2 run drgmm_ros <node> --ros-args --params-file <config_dir>/<file>` would start it
(with `--params-file <robot file>` first for the nodes that use the robot).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

# which nodes a set-up starts, the params files each reads (the robot file first for the robot's users) and the
# robot file of a task: the lists drgmm demo and drgmm teach-sim start their nodes from too
from drgmm_ros.bringup import ROBOT_FILE, robot_params_file, selected_nodes

RVIZ_FILE = "drgmm.rviz"  # in share/drgmm_bringup/rviz
TOPIC_ARGS = (  # launch argument, topic name inside the nodes, description
    ("image_topic", "camera/image_raw", "camera image (sensor_msgs/Image)"),
    ("camera_info_topic", "camera/camera_info", "camera intrinsics (sensor_msgs/CameraInfo)"),
    ("trajectory_topic", "drgmm/joint_trajectory",
     "output JointTrajectory, e.g. /panda_arm_controller/joint_trajectory for a JointTrajectoryController"),
)


def _true(text, name="use_sim"):
    if text.strip().lower() in ("true", "1", "yes", "on"):
        return True
    if text.strip().lower() in ("false", "0", "no", "off"):
        return False
    raise ValueError(f"{name} must be true or false, got {text!r}")


def _policy_overrides(use_sim, controller_action):
    """What the launch arguments set on policy_node beside its params file."""
    out = [{"act_on_context": "execute" if use_sim and not controller_action else "off"}]
    return out + ([{"controller_action": controller_action}] if controller_action else [])


def _nodes(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    use_sim = _true(arg("use_sim"))
    namespace = arg("namespace").strip() or None
    config_dir = arg("config_dir") or os.path.join(get_package_share_directory("drgmm_bringup"), "config")
    task = arg("task").strip()
    # with a task and no model_path, the nodes take the task's model (drgmm_core.tasks.resolve)
    model_path = arg("model_path") or ("" if task else os.path.join(get_package_share_directory("drgmm_ros"),
                                                                     "models", "feeding.npz"))
    remappings = [(inner, arg(name)) for name, inner, _ in TOPIC_ARGS if arg(name) and arg(name) != inner]
    robot_file = str(robot_params_file(task, config_dir, arg("robot_file")))  # its frames checked against the task
    actions = []
    for spec in selected_nodes(use_sim, arg("context_source"), task):
        executable = spec.executable
        parameters = []
        for name in spec.params_files:
            path = robot_file if name == ROBOT_FILE else os.path.join(config_dir, name)
            if os.path.isfile(path):
                parameters.append(path)
            else:
                actions.append(LogInfo(msg=f"drgmm.launch.py: no {path}; {executable} uses its defaults for it"))
        if spec.uses_model and model_path:
            parameters.append({"model_path": model_path})
        if executable == "policy_node":
            parameters += _policy_overrides(use_sim, arg("controller_action"))
        if task:  # every node of the bringup takes the task
            parameters.append({"task": task})
        actions.append(Node(package="drgmm_ros", executable=executable, name=executable, namespace=namespace,
                            output="screen", parameters=parameters, remappings=remappings,
                            ros_arguments=["--log-level", arg("log_level")]))
    if _true(arg("rviz"), "rviz"):
        rviz_config = arg("rviz_config") or os.path.join(get_package_share_directory("drgmm_bringup"), "rviz",
                                                         RVIZ_FILE)
        actions.append(Node(package="rviz2", executable="rviz2", name="rviz2", namespace=namespace, output="screen",
                            arguments=["-d", rviz_config], remappings=remappings))
    return actions


def generate_launch_description():
    args = [
        DeclareLaunchArgument("task", default_value="",
                              description="task of every node: a shipped name (feeding, peg) or a task file "
                                          "(empty: each params file's); its robot.params is the robot file"),
        DeclareLaunchArgument("robot_file", default_value="",
                              description="robot params file of the nodes that use the robot (empty: the task's "
                                          "robot.params, else config_dir's robot.yaml)"),
        DeclareLaunchArgument("use_sim", default_value="true",
                              description="start camera_sim_node and executor_sim_node (simulated scene and arm)"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of every node (empty: the root), e.g. arm1"),
        DeclareLaunchArgument("model_path", default_value="",
                              description="start model of policy_node and learner_node (empty: the task's; "
                                          "without a task share/drgmm_ros/models/feeding.npz)"),
        DeclareLaunchArgument("config_dir", default_value="",
                              description="folder of the params files (empty: share/drgmm_bringup/config)"),
        DeclareLaunchArgument("log_level", default_value="info", description="log level of every node"),
        DeclareLaunchArgument("context_source", default_value="camera",
                              description="camera (perception_node, QR tags), poses (context_node: TF frames and "
                                          "PoseStamped topics of your detector; needs task) or none (your node)"),
        DeclareLaunchArgument("rviz", default_value="false",
                              description="also open rviz2 with rviz_config (robot, TF, camera, detections, plan)"),
        DeclareLaunchArgument("rviz_config", default_value="",
                              description="RViz configuration (empty: share/drgmm_bringup/rviz/drgmm.rviz)"),
        DeclareLaunchArgument("controller_action", default_value="",
                              description="FollowJointTrajectory action of the arm's controller for policy_node "
                                          "(empty: policy.yaml's)"),
    ]
    args += [DeclareLaunchArgument(name, default_value=inner, description=text) for name, inner, text in TOPIC_ARGS]
    return LaunchDescription(args + [OpaqueFunction(function=_nodes)])
