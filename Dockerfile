# drgmm on a full ROS 2 Jazzy install: the colcon workspace ros2_ws (drgmm_interfaces, drgmm_ros, drgmm_bringup)
# built on ros:jazzy-ros-base, so that `ros2 run drgmm_ros policy_node`, `ros2 launch drgmm_bringup
# feeding.launch.py` and `ros2 bag play` work.
#
#   docker build -t drgmm .
#   docker run --rm -it --network host --ipc host drgmm ros2 launch drgmm_bringup feeding.launch.py
#
# DDS stays on this machine by default (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the loopback-only Fast DDS
# profile of drgmm_ros). --network host --ipc host let several containers on one machine talk (loopback UDP and
# shared memory). For nodes on several machines, see ros2_ws/README.md: pass
#   -e ROS_DOMAIN_ID=<id> -e ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
#   -e FASTRTPS_DEFAULT_PROFILES_FILE=/path/profile.xml -e FASTDDS_DEFAULT_PROFILES_FILE=/path/profile.xml
# with a profile that is not restricted to 127.0.0.1 (mounted with -v).
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONUNBUFFERED=1

# Python libraries from Ubuntu and the ROS apt repository. They are built against the system numpy (1.26), as
# are the message packages of rclpy (rosidl's C support uses the numpy C API), so numpy must not come from pip.
# The ROS apt repository keeps only the current release of each package: versions are not pinned here.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
       python3-pip \
       python3-numpy \
       python3-scipy \
       python3-matplotlib \
       python3-tqdm \
       python3-threadpoolctl \
       ros-jazzy-pinocchio \
       ros-jazzy-example-robot-data \
       ros-jazzy-launch-ros \
       ros-jazzy-ros2launch \
       ros-jazzy-rosbag2 \
       ros-jazzy-rosbag2-storage-mcap \
       ros-jazzy-rmw-fastrtps-cpp \
       ros-jazzy-common-interfaces \
       ros-jazzy-control-msgs \
    && rm -rf /var/lib/apt/lists/*

# What Ubuntu lacks, from the package index, pinned (the versions of requirements.txt where they work with the
# system numpy; OpenCV >= 4.8 for QRCodeDetectorAruco, 4.11 being the last release for numpy 1.x). The
# constraint keeps the system numpy.
RUN python3 -c 'import numpy; print(f"numpy=={numpy.__version__}")' > /tmp/system-numpy.txt \
    && pip3 install --break-system-packages --constraint /tmp/system-numpy.txt \
       gudhi==3.13.0 \
       opencv-python-headless==4.11.0.86 \
       zxing-cpp==3.1.1 \
       rosbags==0.11.9 \
       ruamel.yaml==0.19.1 \
       apsw==3.54.1.0 \
       lz4==4.4.5 \
       backports.zstd==1.8.1 \
    && rm /tmp/system-numpy.txt

# The repository (ros2_ws/src/drgmm_ros holds relative symlinks to drgmm_ros/, drgmm_core/ and models/).
COPY . /opt/drgmm/src

# The same three packages as the venv build (tools/build_interfaces.sh builds drgmm_interfaces; drgmm_ros and
# drgmm_bringup are plain Python and data): tests/test_dockerfile.py keeps this list equal to ros2_ws/src.
# control_msgs (FollowJointTrajectory, the action of ros2_control's trajectory controllers) is the real
# ros-jazzy-control-msgs installed above; tools/venv_interfaces/control_msgs is only the venv's stand-in for it.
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
assert all(shipped.path_of(n).is_file() for n in shipped.NAMES), shipped.MODELS_DIR' \
    && ros2 pkg executables drgmm_ros \
    && ros2 run drgmm_ros drgmm --help > /dev/null

# Loopback-only DDS unless the user says otherwise (the nodes keep values that are already set).
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
    FASTRTPS_DEFAULT_PROFILES_FILE=/opt/drgmm/install/drgmm_ros/share/drgmm_ros/config/fastdds_localhost.xml \
    FASTDDS_DEFAULT_PROFILES_FILE=/opt/drgmm/install/drgmm_ros/share/drgmm_ros/config/fastdds_localhost.xml

# An unprivileged user (numeric id, for hosts that do not know the name); its learner journal and models go to
# /home/drgmm/.ros/drgmm_learner unless learner.yaml says otherwise (mount a volume there to keep them).
RUN useradd --create-home --shell /bin/bash --uid 10001 --user-group drgmm \
    && echo '. /opt/ros/jazzy/setup.bash && . /opt/drgmm/install/setup.bash' >> /home/drgmm/.bashrc
USER 10001
WORKDIR /home/drgmm

# Every command runs with ROS and the workspace sourced: `docker run IMAGE ros2 run drgmm_ros policy_node`.
ENTRYPOINT ["/bin/bash", "-c", ". /opt/ros/jazzy/setup.bash && . /opt/drgmm/install/setup.bash && exec \"$@\"", "--"]
CMD ["bash"]
