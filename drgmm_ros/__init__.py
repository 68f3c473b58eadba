"""drgmm_ros: the ROS 2 Jazzy node suite around drgmm_core (perception -> policy -> learner, simulators, tools).

Importing a module of the package changes nothing global. Every entry point (the nodes' ``main``, the ``drgmm``
command, the demo's ``main``) calls :func:`drgmm_ros.env.configure` before ``rclpy.init``, so DDS stays on loopback
unless the user explicitly chose otherwise (see README, "Beyond one machine"), and pins one BLAS thread.
"""

__version__ = "0.1.0"
