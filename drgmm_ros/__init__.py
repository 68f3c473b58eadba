"""drgmm_ros: the ROS 2 Jazzy node suite around drgmm_core (perception -> policy -> learner, simulators, tools).

Importing a module of the package changes nothing global. The entry points pin one BLAS thread and take the DDS
set-up they are given, as every ROS node does; the venv's console scripts (:mod:`drgmm_ros.venv_entry`), the demo
and teach-sim fill in loopback DDS where the user set nothing (:mod:`drgmm_ros.env`; ros2_ws/README.md, "The DDS
environment").
"""

__version__ = "0.1.0"
