"""drgmm_ros: the ROS 2 Jazzy node suite around drgmm_core (perception -> policy -> learner, simulators, tools).

Every entry point calls :func:`drgmm_ros.env.configure` before rclpy is imported, so DDS stays on loopback unless
the user explicitly chose otherwise (see README, "Beyond one machine").
"""

__version__ = "0.1.0"
