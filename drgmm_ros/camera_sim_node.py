"""camera_sim_node: the simulated camera of the feeding scene (embedded default, tests, ``drgmm demo``).

Renders the scene of the current episode with :func:`drgmm_core.robot.vision.render_feeding_scene` — the table, the
soup plate and the apple plate with a QR tag at each centre (payloads ``soup_plate``, ``apple_plate``), the
mannequin's head on its stand with the ``head`` tag on the forehead, ``head_tag_above_mouth`` above the mouth —
through a pinhole camera (intrinsics from ``fov_x_deg`` and the image size, pose from ``camera_eye`` /
``camera_target``), with blur and sensor noise, and publishes at ``rate`` Hz:

* ``/camera/image_raw`` (``sensor_msgs/Image``, sensor-data QoS): ``mono8`` by default (the detector works on
  grey images; a mono camera is what a real setup would use too), or ``bgr8`` (the grey image in 3 channels);
* ``/camera/camera_info`` (``sensor_msgs/CameraInfo``, sensor-data QoS, same stamp): K, no distortion;
* ``/sim/context_truth`` (``std_msgs/Float64MultiArray``, reliable, transient local): the true context of the
  scene in the layout of ``/drgmm/context`` (``drgmm_core.robot.vision.CONTEXT_NAMES``), with the current food,
  once per frame right after the image, and at once when the food changes.

Episodes. Scene k of a run is the k-th draw of :func:`drgmm_core.experiments.feeding.random_scene` from
``numpy.random.default_rng(seed)`` (the table frame is the robot base frame), so a seed replays the same scene
sequence. The scene advances (the next frame shows the new one) when

* a message arrives on ``/sim/next_episode`` (``std_msgs/Empty``): ``executor_sim_node`` publishes one after
  each executed trajectory (right after its reward), so the demo loop gets one scene per episode and a new scene
  after each executed trajectory, with nothing else to coordinate; or
* a reward arrives on ``/drgmm/reward`` (``drgmm_interfaces/Reward``) and ``advance_on_reward`` is true (for a
  setup whose executor does not announce episodes; off by default, or each episode would advance twice); or
* ``episode_period`` > 0 seconds have passed since the last change (a stand-alone camera, e.g. for RViz).

Triggers that arrive between two frames count once: the next frame shows the next scene. The truth is published
with every frame, so the first truth after a trigger is the new scene's.

Food. The truth's ``choice`` is the food the user asked for: the ``food`` parameter (soup|apple), which follows
``/drgmm/food`` (``std_msgs/String``, the topic the perception node listens to as well). With ``random_food`` the
simulator itself plays the user: it draws the food of each episode and publishes it on ``/drgmm/food``.

Each new episode is announced on ``/drgmm/status`` (``diagnostic_msgs/DiagnosticArray``: episode, scene, food).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .node_utils import choices_guard, declare, run  # first: loopback DDS env before rclpy

from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,  # noqa: E402
                       qos_profile_sensor_data)
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from std_msgs.msg import Empty, Float64MultiArray, String  # noqa: E402

from drgmm_core.robot import vision  # noqa: E402
from drgmm_core.errors import DrgmmInputError  # noqa: E402
from drgmm_core.tasks.feeding import Scene, random_scene  # noqa: E402

from . import conversions as conv  # noqa: E402

NODE_NAME = "camera_sim_node"
ENCODINGS = ("mono8", "bgr8")
FOOD_CHOICES = tuple(vision.FOODS)
TRUTH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
NOISE_BANK_MARGIN = 64  # the per-frame noise is a random window of a pre-drawn field this much larger


def _vec3(name: str, value: Any) -> np.ndarray:
    v = np.asarray(list(value), float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise DrgmmInputError(f"parameter {name} must be 3 finite numbers [x, y, z], got {list(value)}")
    return v


class CameraSimNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        P = self._params = {}
        P["rate"] = declare(self, "rate", 15.0, "Frames per second published on /camera/image_raw.",
                            lo=0.1, hi=120.0, read_only=True)
        P["seed"] = declare(self, "seed", 0, "Seed of the scene sequence (scene k = k-th random_scene draw) "
                            "and of the sensor noise.", lo=0, hi=2**31 - 1, read_only=True)
        P["width"] = declare(self, "width", 1280, "Image width (px).", lo=64, hi=4096, read_only=True)
        P["height"] = declare(self, "height", 720, "Image height (px).", lo=48, hi=4096, read_only=True)
        P["fov_x_deg"] = declare(self, "fov_x_deg", float(vision.SIM_CAMERA_FOV_X),
                                 "Horizontal field of view (deg): fx = width / 2 / tan(fov / 2).",
                                 lo=10.0, hi=150.0, read_only=True)
        P["camera_eye"] = declare(self, "camera_eye", [float(v) for v in vision.SIM_CAMERA_EYE],
                                  "Camera position [x, y, z] in the table (robot base) frame (m).", read_only=True)
        P["camera_target"] = declare(self, "camera_target", [float(v) for v in vision.SIM_CAMERA_TARGET],
                                     "Point [x, y, z] the camera looks at, table frame (m); the image x axis "
                                     "stays horizontal.", read_only=True)
        P["tag_size"] = declare(self, "tag_size", float(vision.SIM_TAG_SIZE),
                                "Printed side of each QR code without its quiet zone (m).", lo=0.01, hi=0.5,
                                read_only=True)
        P["plate_height"] = declare(self, "plate_height", float(vision.SIM_PLATE_HEIGHT),
                                    "Height of the plate tags above the table (m).", lo=0.0, hi=0.2,
                                    read_only=True)
        P["head_tag_above_mouth"] = declare(
            self, "head_tag_above_mouth", float(vision.SIM_HEAD_TAG_ABOVE_MOUTH),
            "Height of the head tag's centre above the mouth (m); the perception node's head_offset must be "
            "[0, -this, 0].", lo=0.0, hi=0.3, read_only=True)
        P["table_z"] = declare(self, "table_z", 0.0, "Height of the table top in the robot base frame (m).",
                               lo=-1.0, hi=1.0, read_only=True)
        P["noise"] = declare(self, "noise", 2.0, "Sensor noise standard deviation (grey levels).",
                             lo=0.0, hi=50.0)
        P["blur"] = declare(self, "blur", 0.6, "Optical blur, Gaussian sigma (px).", lo=0.0, hi=10.0)
        P["encoding"] = declare(self, "encoding", "mono8", "Image encoding.", choices=ENCODINGS, read_only=True)
        P["random_yaw"] = declare(self, "random_yaw", True, "Rotate the plate tags at random in each episode.",
                                  read_only=True)
        P["episode_period"] = declare(self, "episode_period", 0.0,
                                      "Seconds between scene changes (0: only on /sim/next_episode or a reward).",
                                      lo=0.0, hi=86400.0, read_only=True)
        P["advance_on_reward"] = declare(self, "advance_on_reward", False,
                                         "Also a new scene after each reward on /drgmm/reward (off when the "
                                         "executor publishes /sim/next_episode).", read_only=True)
        P["food"] = declare(self, "food", "soup", "Food the user asks for (the truth's choice); follows "
                            "/drgmm/food.", choices=FOOD_CHOICES)
        P["random_food"] = declare(self, "random_food", False, "Draw the food of each episode and publish it "
                                   "on /drgmm/food (the simulator plays the user).", read_only=True)
        P["frame_id"] = declare(self, "frame_id", "camera", "frame_id of the image and camera_info headers.",
                                read_only=True)
        eye, target = _vec3("camera_eye", P["camera_eye"]), _vec3("camera_target", P["camera_target"])
        if np.linalg.norm(target - eye) < 1e-6:
            raise DrgmmInputError("camera_eye and camera_target must differ")
        self.camera = vision.feeding_camera(eye, target, int(P["width"]), int(P["height"]), float(P["fov_x_deg"]))
        self._scene_rng = np.random.default_rng(int(P["seed"]))  # random_scene draws only
        self._noise_rng = np.random.default_rng([int(P["seed"]), 1])
        self._extra_rng = np.random.default_rng([int(P["seed"]), 2])  # tag yaws, random food
        self._noise_bank = self._draw_noise_bank()
        self.episode = -1
        self.scene: Scene | None = None
        self._clean: np.ndarray | None = None
        self._last_change = self.get_clock().now()

        self.pub_image = self.create_publisher(Image, "/camera/image_raw", qos_profile_sensor_data)
        self.pub_info = self.create_publisher(CameraInfo, "/camera/camera_info", qos_profile_sensor_data)
        self.pub_truth = self.create_publisher(Float64MultiArray, "/sim/context_truth", TRUTH_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, "/drgmm/status", 10)
        self.pub_food = self.create_publisher(String, "/drgmm/food", 10)
        self.create_subscription(Empty, "/sim/next_episode", self._on_next_episode, 10)
        self.create_subscription(String, "/drgmm/food", self._on_food, 10)
        if P["advance_on_reward"]:
            if conv.Reward is None:
                self.get_logger().warning("drgmm_interfaces is not built: advance_on_reward disabled "
                                          "(run `make venv`)")
            else:
                self.create_subscription(conv.Reward, "/drgmm/reward", self._on_reward, 10)
        self._advance_pending = True  # the first scene
        choices_guard(self, {"food": FOOD_CHOICES})
        self.add_post_set_parameters_callback(self._on_params)
        self.create_timer(1.0 / float(P["rate"]), self._tick)
        self.get_logger().info(
            f"camera {self.camera.width}x{self.camera.height} {P['encoding']} at {P['rate']:g} Hz, seed "
            f"{P['seed']}, scene changes on /sim/next_episode"
            + (", on each /drgmm/reward" if P["advance_on_reward"] else "")
            + (f", every {P['episode_period']:g} s" if P["episode_period"] > 0 else ""))

    # ------------------------------------------------------------------ parameters and triggers
    def _on_params(self, params: list) -> None:
        for p in params:
            if p.name in ("noise", "blur", "food"):
                changed = self._params[p.name] != p.value
                self._params[p.name] = p.value
                if p.name == "blur":
                    self._clean = None  # re-render the scene with the new blur
                if p.name == "food" and changed and self.scene is not None:
                    # the truth with the new food right away, not at the next frame: it leads every context
                    # perceived with that food (the perception needs the food and a frame)
                    self._publish_truth()

    def _publish_truth(self) -> None:
        self.pub_truth.publish(conv.context_to_msg(self.scene.context(self._params["food"]), vision.CONTEXT_NAMES))

    def _on_next_episode(self, msg: Empty) -> None:
        self._advance_pending = True

    def _on_reward(self, msg: Any) -> None:
        self._advance_pending = True

    def _on_food(self, msg: String) -> None:
        food = conv.string_from_msg(msg).strip()
        if food == self._params["food"]:
            return
        if food not in FOOD_CHOICES:
            self.get_logger().warning(f"/drgmm/food: {food!r} is not one of {list(FOOD_CHOICES)}; ignored")
            return
        self.set_parameters([Parameter("food", value=food)])

    # ------------------------------------------------------------------ frames
    def _draw_noise_bank(self) -> np.ndarray:
        h, w = self.camera.height + NOISE_BANK_MARGIN, self.camera.width + NOISE_BANK_MARGIN
        return self._noise_rng.standard_normal((h, w), dtype=np.float32)

    def _new_episode(self) -> None:
        self.episode += 1
        self.scene = random_scene(self._scene_rng, table_z=float(self._params["table_z"]))
        yaw = self._extra_rng.uniform(-np.pi, np.pi, 2)
        self._yaws = tuple(yaw) if self._params["random_yaw"] else (0.0, 0.0)
        self._clean = None
        self._last_change = self.get_clock().now()
        if self._params["random_food"]:
            food = FOOD_CHOICES[int(self._extra_rng.integers(len(FOOD_CHOICES)))]
            self.set_parameters([Parameter("food", value=food)])
            self.pub_food.publish(conv.string_to_msg(food))
        s = self.scene
        self.get_logger().info(f"episode {self.episode}: soup {np.round(s.soup_xy, 3).tolist()}, apple "
                               f"{np.round(s.apple_xy, 3).tolist()}, head {np.round(s.head_xy, 3).tolist()}, "
                               f"food {self._params['food']}")
        self.pub_status.publish(conv.status_to_msg(
            NODE_NAME, "ok", f"episode {self.episode}",
            {"episode": self.episode, "soup_xy": list(s.soup_xy), "apple_xy": list(s.apple_xy),
             "head_xy": list(s.head_xy), "food": self._params["food"]}))

    def _render_clean(self) -> np.ndarray:
        P = self._params
        img = vision.render_feeding_scene(self.camera, self.scene, noise=0.0, blur=float(P["blur"]),
                                          tag_size=float(P["tag_size"]), plate_height=float(P["plate_height"]),
                                          head_tag_above_mouth=float(P["head_tag_above_mouth"]), yaws=self._yaws)
        return img.astype(np.float32)

    def frame(self) -> np.ndarray:
        """The current episode's image with fresh sensor noise (grey uint8, H x W)."""
        if self._clean is None:
            self._clean = self._render_clean()
        noise = float(self._params["noise"])
        if noise <= 0:
            return self._clean.astype(np.uint8)
        dy, dx = self._noise_rng.integers(0, NOISE_BANK_MARGIN, 2)
        field = self._noise_bank[dy:dy + self.camera.height, dx:dx + self.camera.width]
        sign = 1.0 if self._noise_rng.random() < 0.5 else -1.0
        return np.clip(self._clean + (sign * noise) * field, 0, 255).astype(np.uint8)

    def _tick(self) -> None:
        try:
            period = float(self._params["episode_period"])
            if period > 0 and (self.get_clock().now() - self._last_change).nanoseconds * 1e-9 >= period:
                self._advance_pending = True
            if self._advance_pending:
                self._advance_pending = False
                self._new_episode()
            img = self.frame()
            encoding = self._params["encoding"]
            if encoding == "bgr8":
                img = np.repeat(img[:, :, None], 3, axis=2)
            stamp = self.get_clock().now().to_msg()
            frame_id = self._params["frame_id"]
            self.pub_info.publish(conv.camera_info_to_msg(self.camera, stamp, frame_id))
            self.pub_image.publish(conv.image_to_msg(img, encoding, stamp, frame_id))
            self._publish_truth()
        except Exception as exc:  # never die in the timer: say what happened and go on
            self.get_logger().error(f"frame not published: {type(exc).__name__}: {exc}")
            self.pub_status.publish(conv.status_to_msg(NODE_NAME, "error", f"frame not published: {exc}"))


def main(argv: list[str] | None = None) -> int:
    return run(CameraSimNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
