"""camera_sim_node as a process: what it publishes is what the core camera simulator renders."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core.sim import CameraSimulator
from drgmm_core.tasks.feeding.tags import feeding_camera


def test_camera_sim_node_publishes_the_distortion_and_look_it_renders(tmp_path):
    """camera_sim_node with a lens and a look: camera_info carries the model and D, and the image is the core's
    rendering through that lens (noise 0: exactly); a look parameter changes the image at run time, a bad one is
    refused."""
    import rosutil  # noqa: I001 - before rclpy: loopback DDS, this run's domain
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image

    from drgmm_core.robot.vision import Camera
    from drgmm_core.sim import SceneLook
    from drgmm_ros.conversions import vision as vision_conv

    D = [-0.1, 0.02, 5e-4, -5e-4, 0.0, 0.05, 0.01, 0.0]
    sim = rosutil.start_node("camera_sim_node", "--params-file", str(rosutil.CONFIG / "camera_sim.yaml"),
                             "-p", "seed:=3", "-p", "rate:=10.0", "-p", "width:=640", "-p", "height:=480",
                             "-p", "noise:=0.0", "-p", "distortion_model:=rational_polynomial",
                             "-p", f"distortion_coefficients:={D}", "-p", "generator:=qrcode",
                             "-p", "quiet_zone:=4", "-p", "plate:=white", "-p", "texture:=cloth",
                             log=tmp_path / "camera_sim.log")
    ros = rosutil.Participant("camera_sim_look_test")
    images, infos = [], []
    ros.node.create_subscription(Image, "/camera/image_raw", images.append, qos_profile_sensor_data)
    ros.node.create_subscription(CameraInfo, "/camera/camera_info", infos.append, qos_profile_sensor_data)
    try:
        ros.until(lambda: images and infos, "a frame and its camera_info")
        info = infos[-1]
        assert info.distortion_model == "rational_polynomial" and list(info.d) == pytest.approx(D)
        assert (info.width, info.height) == (640, 480)
        cam = Camera.looking_at(feeding_camera().T_table_cam[:3, 3], (0.6, 0.0, 0.1), 640, 480, 70.0, D,
                                "rational_polynomial")
        np.testing.assert_allclose(vision_conv.camera_from_msg(info, cam.T_table_cam).K, cam.K)
        core = CameraSimulator(cam, seed=3, look=SceneLook(noise=0.0, generator="qrcode", quiet_zone=4,
                                                           plate="white", texture="cloth"))
        core.new_episode()
        np.testing.assert_array_equal(vision_conv.image_from_msg(images[-1]), core.frame())
        pinhole = CameraSimulator(cam.pinhole, seed=3, look=core.look)
        pinhole.new_episode()
        assert np.mean(np.abs(pinhole.frame().astype(float) - core.frame()) > 3) > 0.02  # the lens shows
        client = AsyncParameterClient(ros.node, "camera_sim_node")
        assert client.wait_for_services(timeout_sec=rosutil.DEADLINE)
        for name, value in (("plate_colour", [300, 0, 0]), ("generator", "zint"), ("quiet_zone", 40),
                            ("distortion_model", "plumb_bob")):
            result = rosutil.call(lambda n=name, v=value: client.set_parameters([Parameter(n, value=v)]), spin=ros.spin,
                                  what=f"set {name}")
            assert not result.results[0].successful, name
        result = rosutil.call(lambda: client.set_parameters([Parameter("jpeg_quality", value=55)]), spin=ros.spin,
                              what="set jpeg_quality")
        assert result.results[0].successful
        core.set_look(jpeg_quality=55)
        expected = core.frame()
        ros.until(lambda: np.array_equal(vision_conv.image_from_msg(images[-1]), expected), "a JPEG-compressed frame")
        assert sim.poll() is None
    finally:
        ros.close()
        assert rosutil.stop_node(sim) == 0
