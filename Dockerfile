# drgmm on a full ROS 2 Jazzy install: the colcon workspace ros2_ws (drgmm_interfaces, drgmm_ros, drgmm_bringup)
# built on ros:jazzy-ros-base, so that `ros2 run drgmm_ros policy_node`, `ros2 launch drgmm_bringup
# drgmm.launch.py` and `ros2 bag play` work. The dependencies are those of the packages' package.xml (rosdep)
# plus the libraries that only the package index has (pip): ros2_ws/README.md "Build" does the same by hand.
#
#   docker build -t drgmm .
#
# The image sets no DDS variable: a container takes the ROS environment it is given, like any ROS node
# (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, the Fast DDS profile files, RMW_IMPLEMENTATION; unset = the Jazzy
# defaults: domain 0, discovery on the subnet). To keep DDS on this machine, pass the packaged loopback profile:
#
#   P=/opt/drgmm/install/drgmm_ros/share/drgmm_ros/config/fastdds_localhost.xml
#   docker run --rm -it --network host --ipc host -e ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
#       -e FASTRTPS_DEFAULT_PROFILES_FILE=$P -e FASTDDS_DEFAULT_PROFILES_FILE=$P \
#       drgmm ros2 launch drgmm_bringup drgmm.launch.py
#
# --network host --ipc host let containers on one machine talk (loopback UDP and shared memory). Beside a camera
# driver or ros2_control on other machines: the same -e ROS_DOMAIN_ID=<id> as theirs, and a profile of your own
# (mounted with -v) or none; ros2_ws/README.md "Beyond one machine".
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONUNBUFFERED=1

# pip, and the ROS tools a user runs beside the nodes (`ros2 launch`, `ros2 bag` with the mcap storage). The ROS apt
# repository keeps only the current release of each package: versions are not pinned here.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
       python3-pip \
       ros-jazzy-ros2launch \
       ros-jazzy-rosbag2 \
       ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

# What the packages declare (package.xml: the ROS packages, Pinocchio, numpy, SciPy, matplotlib, tqdm), installed
# by rosdep from Ubuntu and the ROS apt repository. numpy comes from apt: the message packages of rclpy are built
# against the system numpy (1.26; rosidl's C support uses the numpy C API). Only the manifests are copied here, so
# that this layer is rebuilt only when they change.
COPY ros2_ws/src/drgmm_interfaces/package.xml /opt/drgmm/src/ros2_ws/src/drgmm_interfaces/package.xml
COPY ros2_ws/src/drgmm_ros/package.xml /opt/drgmm/src/ros2_ws/src/drgmm_ros/package.xml
COPY ros2_ws/src/drgmm_bringup/package.xml /opt/drgmm/src/ros2_ws/src/drgmm_bringup/package.xml
RUN apt-get update \
    && rosdep update --rosdistro jazzy \
    && rosdep install --from-paths /opt/drgmm/src/ros2_ws/src --ignore-src -y --rosdistro jazzy \
    && rm -rf /var/lib/apt/lists/*

# What neither Ubuntu nor the ROS apt repository has (or has too old: OpenCV >= 4.8 for QRCodeDetectorAruco,
# zxing-cpp >= 2.3), from the package index, pinned: the versions of requirements.txt where they work with the
# system numpy (opencv-python-headless 4.11 is the last release for numpy 1.x), with the dependencies of
# example-robot-data (the Panda's URDF, data only: cmeel, jrl-cmakemodules) and of rosbags. The constraint keeps
# the system numpy.
RUN python3 -c 'import numpy; print(f"numpy=={numpy.__version__}")' > /tmp/system-numpy.txt \
    && pip3 install --break-system-packages --constraint /tmp/system-numpy.txt \
       example-robot-data==6.0.0 \
       cmeel==0.62.0 \
       jrl-cmakemodules==2.1.0 \
       opencv-python-headless==4.11.0.86 \
       zxing-cpp==3.1.1 \
       threadpoolctl==3.8.0 \
       rosbags==0.11.9 \
       ruamel.yaml==0.19.1 \
       apsw==3.54.1.0 \
       lz4==4.4.5 \
       backports.zstd==1.8.1 \
    && rm /tmp/system-numpy.txt

# The repository (ros2_ws/src/drgmm_ros holds relative symlinks to drgmm_ros/, drgmm_core/ and models/).
COPY . /opt/drgmm/src

# The same three packages as the venv build (tools/build_interfaces.sh builds drgmm_interfaces; drgmm_ros and
# drgmm_bringup are plain Python and data): tests/install/test_dockerfile.py keeps this list equal to ros2_ws/src.
# control_msgs (FollowJointTrajectory, the action of ros2_control's trajectory controllers) is the real
# ros-jazzy-control-msgs that rosdep installed above (drgmm_ros/package.xml); tools/venv_interfaces/control_msgs is
# only the venv's stand-in for it.
WORKDIR /opt/drgmm/src/ros2_ws
RUN . /opt/ros/jazzy/setup.bash \
    && colcon build \
       --packages-select drgmm_interfaces drgmm_ros drgmm_bringup \
       --install-base /opt/drgmm/install \
       --build-base /tmp/colcon-build \
       --cmake-args -DBUILD_TESTING=OFF \
    && rm -rf /tmp/colcon-build log \
    && . /opt/drgmm/install/setup.bash \
    && python3 -c 'import cv2, zxingcpp, pinocchio, rosbags, drgmm_ros.conversions; cv2.QRCodeDetectorAruco; \
from drgmm_interfaces.msg import Rollout, Context; Rollout(); Context(); \
from drgmm_interfaces.action import Act; Act.Goal(); from drgmm_interfaces.srv import SubmitReward; \
from control_msgs.action import FollowJointTrajectory; FollowJointTrajectory.Goal(); \
from drgmm_core.experiments import shipped; \
assert all(shipped.path_of(n).is_file() for n in shipped.NAMES), shipped.MODELS_DIR; \
from drgmm_core.robot.kinematics import panda_urdf_path; assert panda_urdf_path().is_file()' \
    && ros2 pkg executables drgmm_ros \
    && ros2 run drgmm_ros drgmm --help > /dev/null

# An unprivileged user (numeric id, for hosts that do not know the name); its learner journal and models go to
# /home/drgmm/.ros/drgmm_learner unless learner.yaml says otherwise (mount a volume there to keep them).
RUN useradd --create-home --shell /bin/bash --uid 10001 --user-group drgmm \
    && echo '. /opt/ros/jazzy/setup.bash && . /opt/drgmm/install/setup.bash' >> /home/drgmm/.bashrc
USER 10001
WORKDIR /home/drgmm

# Every command runs with ROS and the workspace sourced: `docker run IMAGE ros2 run drgmm_ros policy_node`.
ENTRYPOINT ["/bin/bash", "-c", ". /opt/ros/jazzy/setup.bash && . /opt/drgmm/install/setup.bash && exec \"$@\"", "--"]
CMD ["bash"]
