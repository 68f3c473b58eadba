"""camera_sim_node: the simulated camera of a task's scene (feeding, peg, a task file's ``scene`` section: ``task``;
the embedded default, the tests, ``drgmm demo``).

A thin ROS shell on :class:`drgmm_core.sim.camera.CameraSimulator`: images, camera_info, the camera's frames and the
true context of the current episode's scene; the scene changes with each episode.

Topics, services, actions, parameters: ``docs/nodes.md``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Empty, String

from drgmm_core.errors import DrgmmInputError, error_line
from drgmm_core.robot.vision import Camera
from drgmm_core.robot.vision.camera import DISTORTION_MODELS
from drgmm_core.sim.camera import (FOOD_CHOICES, SIM_BASE_FRAME, SIM_CAMERA_BODY_FRAME,
                                   SIM_CAMERA_FRAME, CameraSimulator, SceneLook, as_encoding, camera_frames,
                                   scenes_for, vec3)
from drgmm_core.sim.executor import ExecutorSettings
from drgmm_core.settings import Setting, SettingsTable
from drgmm_core.tasks.feeding import tags as look
from drgmm_core.tasks.task_file import load_task

from .conversions import (context as context_conv, geometry as geometry_conv, interfaces as interfaces_conv,
                          learning as learning_conv, std as std_conv, vision as vision_conv)
from .node_utils import (StatusPublisher, declare_table, latched_qos, reliable_qos, run,
                         table_changes)

NODE_NAME = "camera_sim_node"
ENCODINGS = ("mono8", "bgr8")
#: depth of the images' and camera_info's reliable keep-last queue
IMAGE_QOS_DEPTH = 5
#: camera_sim_node's parameters: its own, then the look's (:class:`drgmm_core.sim.camera.SceneLook`)
PARAMETERS = SettingsTable(NODE_NAME, [
    Setting("task", str, "feeding", "The task whose scene is simulated: a shipped task's name (feeding, peg) or a "
            "task file (of one of them, or with a scene section); sim/context_truth has its context's layout.",
            read_only=True),
    Setting("rate", float, 15.0, "Frames per second published on camera/image_raw and camera/camera_info (and "
            "sim/context_truth).", range=(0.1, 120.0), unit="Hz", read_only=True),
    Setting("seed", int, 0, "Seed of the scene sequence (scene k = the task's k-th scene drawn from "
            "numpy.random.default_rng(seed): feeding's or peg's random_scene, a task file's scene section) and "
            "of the sensor noise.", range=(0, 2**31 - 1), read_only=True),
    Setting("width", int, 1280, "Image width.", range=(64, 4096), unit="px", read_only=True),
    Setting("height", int, 720, "Image height.", range=(48, 4096), unit="px", read_only=True),
    Setting("fov_x_deg", float, float(look.SIM_CAMERA_FOV_X), "Horizontal field of view: fx = fy = width / 2 / "
            "tan(fov / 2), principal point at the centre.", range=(10.0, 150.0), unit="deg", read_only=True),
    Setting("camera_eye", float, tuple(float(v) for v in look.SIM_CAMERA_EYE), "Camera position [x, y, z] in "
            "base_frame (the robot base); published on /tf_static, where the perception node finds it.", unit="m",
            array=True, read_only=True),
    Setting("camera_target", float, tuple(float(v) for v in look.SIM_CAMERA_TARGET), "Point [x, y, z] the camera "
            "looks at, in base_frame; the image x axis stays horizontal.", unit="m", array=True, read_only=True),
    replace(ExecutorSettings.TABLE["table_z"], read_only=True),  # the one table height of the scene
    Setting("encoding", str, "mono8", "Image encoding: mono8 (grey), or bgr8 (the grey image in 3 channels).",
            choices=ENCODINGS, read_only=True),
    Setting("random_yaw", bool, True, "Rotate the plate tags at random in each episode.", read_only=True),
    Setting("episode_period", float, 0.0, "Seconds between scene changes (0: only on sim/next_episode, a layout "
            "on sim/arrange or, with advance_on_reward, a reward).", range=(0.0, 86400.0), unit="s",
            read_only=True),
    Setting("advance_on_reward", bool, False, "Also a new scene after each reward on drgmm/reward (leave it off "
            "when the executor publishes sim/next_episode).", read_only=True),
    Setting("food", str, "soup", "Food the user asks for (the truth's choice); follows drgmm/food unless "
            "random_food.", choices=FOOD_CHOICES),
    Setting("random_food", bool, False, "Draw the food of each episode and publish it on drgmm/food (the simulator "
            "plays the user, and follows no food from drgmm/food: its own announcements come back there).",
            read_only=True),
    Setting("frame_id", str, SIM_CAMERA_FRAME, "frame_id of the image and camera_info headers: the camera's "
            "optical frame (z forward, x right, y down).", read_only=True),
    Setting("camera_frame", str, SIM_CAMERA_BODY_FRAME, "The camera's body frame (x forward, y left, z up), parent "
            "of frame_id on /tf_static.", read_only=True),
    Setting("base_frame", str, SIM_BASE_FRAME, "The frame the scene is laid out in (the robot base: the simulated "
            "arm's root link): parent of camera_frame on /tf_static, frame_id of sim/context_truth.",
            read_only=True),
    Setting("publish_tf", bool, True, "Publish camera_frame in base_frame and frame_id in camera_frame on "
            "/tf_static (latched).", read_only=True),
    Setting("distortion_model", str, "plumb_bob", "Lens distortion model (the CameraInfo distortion_model).",
            choices=tuple(DISTORTION_MODELS), read_only=True),
    Setting("distortion_coefficients", float, (0.0,) * 5, "Lens distortion D of distortion_model (plumb_bob: k1 k2 "
            "p1 p2 [k3]; rational_polynomial: k1 k2 p1 p2 k3 k4 k5 k6; equidistant: k1 k2 k3 k4); all zeros = no "
            "distortion. Published on camera_info.", array=True, read_only=True),
    *SceneLook.TABLE,
], SceneLook.TABLE.rules)
#: the look's parameters changeable at run time (the scene is rendered again), and every run-time parameter
LOOK = tuple(s.name for s in SceneLook.TABLE if not s.read_only)
RUNTIME = tuple(s.name for s in PARAMETERS if not s.read_only)


def declare_parameters(node: Node) -> dict[str, Any]:
    """Declare every parameter of the camera simulator (:data:`PARAMETERS`); returns their values, checked."""
    return declare_table(node, PARAMETERS)


def look_from(P: dict[str, Any], base: SceneLook | None = None) -> SceneLook:
    """The :class:`SceneLook` of the parameter values ``P`` (its settings among them) over ``base``; a
    DrgmmInputError says which value is bad."""
    base = SceneLook() if base is None else base
    return replace(base, **{k: v for k, v in P.items() if k in SceneLook.TABLE})


def simulator_from(P: dict[str, Any]) -> CameraSimulator:
    """The core simulator of the parameter values ``P``."""
    eye, target = vec3("camera_eye", P["camera_eye"]), vec3("camera_target", P["camera_target"])
    if np.linalg.norm(target - eye) < 1e-6:
        raise DrgmmInputError("camera_eye and camera_target must differ")
    camera = Camera.looking_at(eye, target, int(P["width"]), int(P["height"]), float(P["fov_x_deg"]),
                               [float(v) for v in P["distortion_coefficients"]], str(P["distortion_model"]))
    return CameraSimulator(camera, int(P["seed"]), look_from(P), float(P["table_z"]), bool(P["random_yaw"]),
                           scenes=scenes_for(load_task(P["task"])))


class CameraSimNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        interfaces_conv.require_interfaces()  # the truth is a drgmm_interfaces/Context
        P = self._params = declare_parameters(self)
        self.task = load_task(P["task"])
        self.sim = simulator_from(P)
        self.camera = self.sim.camera
        self._last_change = self.get_clock().now()
        self._advance_pending = True  # the first scene

        self.pub_image = self.create_publisher(Image, "camera/image_raw", reliable_qos(IMAGE_QOS_DEPTH))
        self.pub_info = self.create_publisher(CameraInfo, "camera/camera_info", reliable_qos(IMAGE_QOS_DEPTH))
        self.tf_static = None
        if P["publish_tf"]:
            self._publish_frames()
        self.pub_truth = self.create_publisher(context_conv.Context, "sim/context_truth", latched_qos())
        self.status = StatusPublisher(self)
        self.pub_food = self.create_publisher(String, "drgmm/food", 10)
        self.create_subscription(Empty, "sim/next_episode", self._on_next_episode, 10)
        self._arranged: Any = None
        if interfaces_conv.interfaces_available():
            self.create_subscription(context_conv.Context, "sim/arrange", self._on_arrange, 10)
        if not P["random_food"]:  # else this node is the user: a late echo of its own would undo a later episode's
            self.create_subscription(String, "drgmm/food", self._on_food, 10)
        if P["advance_on_reward"]:
            if interfaces_conv.interfaces_available():
                self.create_subscription(learning_conv.Reward, "drgmm/reward", self._on_next_episode, 10)
            else:
                self.get_logger().warning(f"{interfaces_conv.INTERFACES_MISSING}: advance_on_reward disabled")
        self.add_on_set_parameters_callback(self._check_params)
        self.add_post_set_parameters_callback(self._on_params)
        self.create_timer(1.0 / float(P["rate"]), self._tick)
        self.get_logger().info(
            f"camera {self.camera.width}x{self.camera.height} {P['encoding']} at {P['rate']:g} Hz, seed "
            f"{P['seed']}, scene changes on sim/next_episode"
            + (", on each drgmm/reward" if P["advance_on_reward"] else "")
            + (f", every {P['episode_period']:g} s" if P["episode_period"] > 0 else ""))

    def _publish_frames(self) -> None:
        """The camera's body and optical frames on /tf_static (latched: sent once)."""
        P = self._params
        names = [str(P[k]) for k in ("base_frame", "camera_frame", "frame_id")]
        if len(set(names)) != 3 or not all(names):
            raise DrgmmInputError(f"base_frame, camera_frame and frame_id must be three different non-empty frames, "
                                  f"got {names}")
        if geometry_conv.TFMessage is None:
            self.get_logger().warning(f"{geometry_conv.TF2_MSGS_MISSING}: the camera's frames are not published")
            return
        from .tf import StaticBroadcaster

        T_base_body, T_body_optical = camera_frames(self.camera.T_table_cam)
        stamp = self.get_clock().now().to_msg()
        self.tf_static = StaticBroadcaster(self)
        self.tf_static.send([geometry_conv.transform_to_msg(T_base_body, names[0], names[1], stamp),
                             geometry_conv.transform_to_msg(T_body_optical, names[1], names[2], stamp)])
        self.get_logger().info(f"/tf_static: {names[0]} -> {names[1]} -> {names[2]}")

    @property
    def scene(self):
        return None if self.sim.episode is None else self.sim.episode.scene

    @property
    def episode(self) -> int:
        return -1 if self.sim.episode is None else self.sim.episode.index

    # ------------------------------------------------------------------ parameters and triggers
    def _check_params(self, params: list) -> SetParametersResult:
        """Refuse a change the table refuses (e.g. a plate_colour that is not 3 values in [0, 255])."""
        try:
            table_changes(PARAMETERS, self._params, params)
        except DrgmmInputError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_params(self, params: list) -> None:
        for p in params:
            if p.name not in RUNTIME:
                continue
            changed = self._params[p.name] != p.value
            self._params[p.name] = p.value
            if p.name in LOOK:  # the scene is rendered again unless only noise or JPEG changed
                new = look_from({p.name: p.value}, self.sim.look)
                self.sim.set_look(**{p.name: getattr(new, p.name)})
            elif changed and self.scene is not None:
                # the truth with the new food right away, not at the next frame: it leads every context
                # perceived with that food (the perception needs the food and a frame)
                self._publish_truth()

    def _publish_truth(self) -> None:
        self.pub_truth.publish(context_conv.context_to_msg(self.sim.truth(self._params["food"]),
                                                           self.task.context_names,
                                                           self.get_clock().now().to_msg(),
                                                           str(self._params["base_frame"])))

    def _on_next_episode(self, msg: Any) -> None:
        self._advance_pending = True

    def _on_arrange(self, msg: Any) -> None:
        try:
            values = context_conv.context_from_msg(msg, self.task.context_names).values
            scene = self.sim.scenes.arranged(values, self.sim.table_z)
        except DrgmmInputError as exc:
            self.get_logger().warning(f"sim/arrange refused: {exc}")
            return
        self._arranged = scene

    def _on_food(self, msg: String) -> None:
        food = std_conv.string_from_msg(msg).strip()
        if food == self._params["food"]:
            return
        if food not in FOOD_CHOICES:
            self.get_logger().warning(f"drgmm/food: {food!r} is not one of {list(FOOD_CHOICES)}; ignored")
            return
        self.set_parameters([Parameter("food", value=food)])

    # ------------------------------------------------------------------ frames
    def _new_episode(self, scene: Any = None) -> None:
        ep = self.sim.new_episode(draw_food=bool(self._params["random_food"]), scene=scene)
        self._last_change = self.get_clock().now()
        if ep.food is not None:
            self.set_parameters([Parameter("food", value=ep.food)])
            self.pub_food.publish(std_conv.string_to_msg(ep.food))
        values = self.sim.scenes.describe(ep.scene)
        if self.task.choices:
            values["food"] = self._params["food"]
        self.get_logger().info(f"episode {ep.index}: " + ", ".join(
            f"{k} {np.round(v, 3).tolist()}" if not isinstance(v, str) else f"{k} {v}" for k, v in values.items()))
        self.status.publish("ok", f"episode {ep.index}", {"episode": ep.index, **values})

    def frame(self) -> np.ndarray:
        """The current episode's image with fresh sensor noise (grey uint8, H x W)."""
        return self.sim.frame()

    def _tick(self) -> None:
        try:
            period = float(self._params["episode_period"])
            if period > 0 and (self.get_clock().now() - self._last_change).nanoseconds * 1e-9 >= period:
                self._advance_pending = True
            if self._arranged is not None:
                scene, self._arranged, self._advance_pending = self._arranged, None, False
                self._new_episode(scene)
            elif self._advance_pending:
                self._advance_pending = False
                self._new_episode()
            encoding = self._params["encoding"]
            img = as_encoding(self.sim.frame(), encoding)
            stamp = self.get_clock().now().to_msg()
            frame_id = self._params["frame_id"]
            self.pub_info.publish(vision_conv.camera_info_to_msg(self.camera, stamp, frame_id))
            self.pub_image.publish(vision_conv.image_to_msg(img, encoding, stamp, frame_id))
            self._publish_truth()
        except Exception as exc:  # never die in the timer: say what happened and go on
            self.get_logger().error(f"frame not published: {error_line(exc)}")
            self.status.publish("error", f"frame not published: {exc}")


def main(argv: list[str] | None = None) -> int:
    """``camera_sim_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(CameraSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
