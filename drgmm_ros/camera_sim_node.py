"""camera_sim_node: the simulated camera of the feeding scene (the embedded default, the tests, ``drgmm demo``).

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

from drgmm_core.errors import DrgmmInputError
from drgmm_core.robot.vision import Camera
from drgmm_core.robot.vision.camera import DISTORTION_MODELS
from drgmm_core.robot.vision.rendering import GENERATORS, PATTERNS, TEXTURES
from drgmm_core.sim.camera import (FOOD_CHOICES, QUIET_ZONE_RANGE, SIM_BASE_FRAME, SIM_CAMERA_BODY_FRAME,
                                   SIM_CAMERA_FRAME, CameraSimulator, SceneLook, as_encoding, camera_frames, vec3)
from drgmm_core.tasks.feeding import CONTEXT_NAMES, layout_ok, scene_from_context
from drgmm_core.tasks.feeding import tags as look

from . import conversions as conv
from .node_utils import StatusPublisher, choices_guard, declare, latched_qos, reliable_qos, run

NODE_NAME = "camera_sim_node"
ENCODINGS = ("mono8", "bgr8")
#: depth of the images' and camera_info's reliable keep-last queue
IMAGE_QOS_DEPTH = 5
#: the parameters of the look (SceneLook fields of the same names), changeable at run time
LOOK = ("noise", "blur", "generator", "quiet_zone", "plate", "plate_colour", "plate_pattern", "pattern_period",
        "texture", "texture_seed", "light_gradient", "light_angle", "jpeg_quality")
RUNTIME = LOOK + ("food",)  # the parameters changeable at run time


def declare_parameters(node: Node) -> dict[str, Any]:
    """Declare every parameter of the camera simulator (``config/camera_sim.yaml``); returns their values."""
    ro = {"read_only": True}
    P = {"rate": declare(node, "rate", 15.0, "Frames per second published on camera/image_raw.", lo=0.1,
                         hi=120.0, **ro),
         "seed": declare(node, "seed", 0, "Seed of the scene sequence (scene k = k-th random_scene draw) and of the "
                         "sensor noise.", lo=0, hi=2**31 - 1, **ro),
         "width": declare(node, "width", 1280, "Image width (px).", lo=64, hi=4096, **ro),
         "height": declare(node, "height", 720, "Image height (px).", lo=48, hi=4096, **ro),
         "fov_x_deg": declare(node, "fov_x_deg", float(look.SIM_CAMERA_FOV_X), "Horizontal field of view (deg): "
                              "fx = width / 2 / tan(fov / 2).", lo=10.0, hi=150.0, **ro),
         "camera_eye": declare(node, "camera_eye", [float(v) for v in look.SIM_CAMERA_EYE], "Camera position "
                               "[x, y, z] in the table (robot base) frame (m).", **ro),
         "camera_target": declare(node, "camera_target", [float(v) for v in look.SIM_CAMERA_TARGET], "Point "
                                  "[x, y, z] the camera looks at, table frame (m); the image x axis stays "
                                  "horizontal.", **ro),
         "tag_size": declare(node, "tag_size", float(look.SIM_TAG_SIZE), "Printed side of each QR code without "
                             "its quiet zone (m).", lo=0.01, hi=0.5, **ro),
         "plate_height": declare(node, "plate_height", float(look.SIM_PLATE_HEIGHT), "Height of the plate tags "
                                 "above the table (m).", lo=0.0, hi=0.2, **ro),
         "head_tag_above_mouth": declare(node, "head_tag_above_mouth", float(look.SIM_HEAD_TAG_ABOVE_MOUTH),
                                         "Height of the head tag's centre above the mouth (m); the perception "
                                         "node's head_offset must be [0, -this, 0].", lo=0.0, hi=0.3, **ro),
         "table_z": declare(node, "table_z", 0.0, "Height of the table top in the robot base frame (m).", lo=-1.0,
                            hi=1.0, **ro),
         "noise": declare(node, "noise", 2.0, "Sensor noise standard deviation (grey levels).", lo=0.0, hi=50.0),
         "blur": declare(node, "blur", 0.6, "Optical blur, Gaussian sigma (px).", lo=0.0, hi=10.0),
         "encoding": declare(node, "encoding", "mono8", "Image encoding.", choices=ENCODINGS, **ro),
         "random_yaw": declare(node, "random_yaw", True, "Rotate the plate tags at random in each episode.", **ro),
         "episode_period": declare(node, "episode_period", 0.0, "Seconds between scene changes (0: only on "
                                   "sim/next_episode or a reward).", lo=0.0, hi=86400.0, **ro),
         "advance_on_reward": declare(node, "advance_on_reward", False, "Also a new scene after each reward on "
                                      "drgmm/reward (off when the executor publishes sim/next_episode).", **ro),
         "food": declare(node, "food", "soup", "Food the user asks for (the truth's choice); follows drgmm/food.",
                         choices=FOOD_CHOICES),
         "random_food": declare(node, "random_food", False, "Draw the food of each episode and publish it on "
                                "drgmm/food (the simulator plays the user).", **ro),
         "frame_id": declare(node, "frame_id", SIM_CAMERA_FRAME, "frame_id of the image and camera_info headers: "
                             "the camera's optical frame (z forward, x right, y down).", **ro),
         "camera_frame": declare(node, "camera_frame", SIM_CAMERA_BODY_FRAME, "The camera's body frame (x forward, "
                                 "y left, z up), parent of frame_id on /tf_static.", **ro),
         "base_frame": declare(node, "base_frame", SIM_BASE_FRAME, "The frame the scene is laid out in (the robot "
                               "base: the simulated arm's root link): parent of camera_frame on /tf_static, "
                               "frame_id of sim/context_truth.", **ro),
         "publish_tf": declare(node, "publish_tf", True, "Publish camera_frame in base_frame and frame_id in "
                               "camera_frame on /tf_static.", **ro),
         "distortion_model": declare(node, "distortion_model", "plumb_bob", "Lens distortion model (the "
                                     "CameraInfo distortion_model).", choices=tuple(DISTORTION_MODELS), **ro),
         "distortion_coefficients": declare(node, "distortion_coefficients", [0.0] * 5, "Lens distortion D of "
                                            "distortion_model (plumb_bob: k1 k2 p1 p2 [k3]; rational_polynomial: "
                                            "k1 k2 p1 p2 k3 k4 k5 k6; equidistant: k1 k2 k3 k4); all zeros = no "
                                            "distortion. Published on camera_info.", **ro)}
    P.update(_declare_look(node))
    return P


def _declare_look(node: Node) -> dict[str, Any]:
    """Declare the printed codes' and the scene's look parameters (:class:`SceneLook`'s defaults)."""
    d = SceneLook()
    return {
        "generator": declare(node, "generator", d.generator, "QR code generator of the printed codes, each with its "
                             "own defaults (segno and qrcode are Python packages of the test extra).",
                             choices=GENERATORS),
        "quiet_zone": declare(node, "quiet_zone", d.quiet_zone, "White margin around each code (modules), outside "
                              "tag_size.", lo=QUIET_ZONE_RANGE[0], hi=QUIET_ZONE_RANGE[1]),
        "plate": declare(node, "plate", d.plate, "Look of the plates under the tags.", choices=look.PLATES),
        "plate_colour": declare(node, "plate_colour", list(d.plate_colour), "RGB [0-255] x 3 of colour plates and "
                                "of the pattern plates' bands (drawn as its grey level)."),
        "plate_pattern": declare(node, "plate_pattern", d.plate_pattern, "Pattern of pattern plates.",
                                 choices=PATTERNS),
        "pattern_period": declare(node, "pattern_period", d.pattern_period, "Period of the plates' pattern (m).",
                                  lo=0.001, hi=0.1),
        "texture": declare(node, "texture", d.texture, "Table texture.", choices=TEXTURES),
        "texture_seed": declare(node, "texture_seed", d.texture_seed, "Seed of the table texture's random "
                                "features (0 = the original sinusoid's phase).", lo=0, hi=2**31 - 1),
        "light_gradient": declare(node, "light_gradient", d.light_gradient, "Strength of a linear light gradient "
                                  "across the image (0 = even light, 0.4 = +-40 %).", lo=0.0, hi=0.9),
        "light_angle": declare(node, "light_angle", d.light_angle, "Direction of the light gradient (rad, image x "
                               "toward image y).", lo=-3.15, hi=3.15),
        "jpeg_quality": declare(node, "jpeg_quality", d.jpeg_quality, "JPEG quality each frame is compressed with "
                                "(0 = none).", lo=0, hi=100)}


def look_from(P: dict[str, Any], base: SceneLook | None = None) -> SceneLook:
    """The :class:`SceneLook` of the parameter values ``P`` (the :data:`LOOK` ones and the tag geometry); a
    DrgmmInputError says which value is bad."""
    base = SceneLook() if base is None else base
    geometry = {k: float(P[k]) for k in ("tag_size", "plate_height", "head_tag_above_mouth") if k in P}
    values = {k: (tuple(int(v) for v in P[k]) if k == "plate_colour" else P[k]) for k in LOOK if k in P}
    try:
        return replace(base, **geometry, **values)
    except (TypeError, ValueError) as exc:
        raise DrgmmInputError(str(exc)) from None


def simulator_from(P: dict[str, Any]) -> CameraSimulator:
    """The core simulator of the parameter values ``P``."""
    eye, target = vec3("camera_eye", P["camera_eye"]), vec3("camera_target", P["camera_target"])
    if np.linalg.norm(target - eye) < 1e-6:
        raise DrgmmInputError("camera_eye and camera_target must differ")
    camera = Camera.looking_at(eye, target, int(P["width"]), int(P["height"]), float(P["fov_x_deg"]),
                               [float(v) for v in P["distortion_coefficients"]], str(P["distortion_model"]))
    return CameraSimulator(camera, int(P["seed"]), look_from(P), float(P["table_z"]), bool(P["random_yaw"]))


class CameraSimNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        conv.require_interfaces()  # the truth is a drgmm_interfaces/Context
        P = self._params = declare_parameters(self)
        self.sim = simulator_from(P)
        self.camera = self.sim.camera
        self._last_change = self.get_clock().now()
        self._advance_pending = True  # the first scene

        self.pub_image = self.create_publisher(Image, "camera/image_raw", reliable_qos(IMAGE_QOS_DEPTH))
        self.pub_info = self.create_publisher(CameraInfo, "camera/camera_info", reliable_qos(IMAGE_QOS_DEPTH))
        self.tf_static = None
        if P["publish_tf"]:
            self._publish_frames()
        self.pub_truth = self.create_publisher(conv.Context, "sim/context_truth", latched_qos())
        self.status = StatusPublisher(self)
        self.pub_food = self.create_publisher(String, "drgmm/food", 10)
        self.create_subscription(Empty, "sim/next_episode", self._on_next_episode, 10)
        self._arranged: Any = None
        if conv.interfaces_available():
            self.create_subscription(conv.Context, "sim/arrange", self._on_arrange, 10)
        self.create_subscription(String, "drgmm/food", self._on_food, 10)
        if P["advance_on_reward"]:
            if conv.interfaces_available():
                self.create_subscription(conv.Reward, "drgmm/reward", self._on_next_episode, 10)
            else:
                self.get_logger().warning(f"{conv.INTERFACES_MISSING}: advance_on_reward disabled")
        choices_guard(self, {"food": FOOD_CHOICES, "generator": GENERATORS, "plate": look.PLATES,
                             "plate_pattern": PATTERNS, "texture": TEXTURES}, self._check_look)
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
        if conv.TFMessage is None:
            self.get_logger().warning(f"{conv.TF2_MSGS_MISSING}: the camera's frames are not published")
            return
        from .tf import StaticBroadcaster

        T_base_body, T_body_optical = camera_frames(self.camera.T_table_cam)
        stamp = self.get_clock().now().to_msg()
        self.tf_static = StaticBroadcaster(self)
        self.tf_static.send([conv.transform_to_msg(T_base_body, names[0], names[1], stamp),
                             conv.transform_to_msg(T_body_optical, names[1], names[2], stamp)])
        self.get_logger().info(f"/tf_static: {names[0]} -> {names[1]} -> {names[2]}")

    @property
    def scene(self):
        return None if self.sim.episode is None else self.sim.episode.scene

    @property
    def episode(self) -> int:
        return -1 if self.sim.episode is None else self.sim.episode.index

    # ------------------------------------------------------------------ parameters and triggers
    def _check_look(self, params: list) -> SetParametersResult | None:
        """Refuse a look change SceneLook refuses (e.g. a plate_colour that is not 3 values in [0, 255])."""
        changes = {p.name: p.value for p in params if p.name in LOOK}
        if changes:
            try:
                look_from(changes, self.sim.look)
            except DrgmmInputError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return None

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
        self.pub_truth.publish(conv.context_to_msg(self.sim.truth(self._params["food"]), CONTEXT_NAMES,
                                                   self.get_clock().now().to_msg(),
                                                   str(self._params["base_frame"])))

    def _on_next_episode(self, msg: Any) -> None:
        self._advance_pending = True

    def _on_arrange(self, msg: Any) -> None:
        try:
            values = conv.context_from_msg(msg, CONTEXT_NAMES).values
            scene, _ = scene_from_context(values, self.sim.table_z)
            if not layout_ok(scene.soup_xy, scene.apple_xy, scene.head_xy):
                raise DrgmmInputError("the plates are too close together or the head too close to a plate")
        except DrgmmInputError as exc:
            self.get_logger().warning(f"sim/arrange refused: {exc}")
            return
        self._arranged = scene

    def _on_food(self, msg: String) -> None:
        food = conv.string_from_msg(msg).strip()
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
            self.pub_food.publish(conv.string_to_msg(ep.food))
        s = ep.scene
        self.get_logger().info(f"episode {ep.index}: soup {np.round(s.soup_xy, 3).tolist()}, apple "
                               f"{np.round(s.apple_xy, 3).tolist()}, head {np.round(s.head_xy, 3).tolist()}, "
                               f"food {self._params['food']}")
        self.status.publish("ok", f"episode {ep.index}", {
            "episode": ep.index, "soup_xy": list(s.soup_xy), "apple_xy": list(s.apple_xy),
            "head_xy": list(s.head_xy), "food": self._params["food"]})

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
            self.pub_info.publish(conv.camera_info_to_msg(self.camera, stamp, frame_id))
            self.pub_image.publish(conv.image_to_msg(img, encoding, stamp, frame_id))
            self._publish_truth()
        except Exception as exc:  # never die in the timer: say what happened and go on
            self.get_logger().error(f"frame not published: {type(exc).__name__}: {exc}")
            self.status.publish("error", f"frame not published: {exc}")


def main(argv: list[str] | None = None) -> int:
    """``camera_sim_node`` entry point: one BLAS thread, DDS as given (:func:`drgmm_ros.node_utils.run`)."""
    return run(CameraSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
