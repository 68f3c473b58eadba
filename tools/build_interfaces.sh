#!/usr/bin/env bash
# Build the ROS 2 interface packages of the venv with plain CMake against the
# ROS 2 Jazzy wheels of that venv, and install them INTO it (the venv is the ROS
# prefix of the wheels: <venv>/share, <venv>/lib, <venv>/include,
# <venv>/lib/pythonX.Y/site-packages):
#   - ros2_ws/src/drgmm_interfaces (our messages, the Act action, the
#     SubmitReward service), also built by colcon in the workspace;
#   - tools/venv_interfaces/control_msgs (FollowJointTrajectory and its
#     tolerances, GripperCommand, as control_msgs 5.x for Jazzy defines them): venv only, since
#     no control_msgs wheel exists; a full Jazzy install has the real package.
#   - tools/venv_interfaces/tf2_msgs (TFMessage, the type of /tf and /tf_static,
#     as tf2_msgs 0.36 for Jazzy defines it): venv only, as control_msgs.
#
#   tools/build_interfaces.sh [VENV]        (default: .venv next to tools/)
#   tools/build_interfaces.sh --clean [VENV]  (fresh build directories)
#
# Idempotent: when the sources, this script, the CMake fixups and the pinned
# build wheels are unchanged since the last successful install, it exits at once.
#
# After it, `VENV/bin/python -c "import drgmm_interfaces.msg, control_msgs.action, tf2_msgs.msg"`
# works with no environment set by hand: the libraries go to VENV/lib, which the
# wheels' ros_wheels_bootstrapper (a .pth hook run by every venv python) puts on
# LD_LIBRARY_PATH before re-executing the interpreter, exactly as for the
# wheels' own message packages.
#
# On a regular ROS 2 install use colcon instead; drgmm_interfaces is a standard
# ament_cmake package and needs none of this.
set -euo pipefail

clean=0
if [[ "${1:-}" == "--clean" ]]; then
  clean=1
  shift
fi

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${1:-$repo/.venv}"
venv="$(cd "$venv" && pwd)"
py="$venv/bin/python"
# name=source directory, in build order (none depends on another)
packages=(
  "control_msgs=tools/venv_interfaces/control_msgs"
  "tf2_msgs=tools/venv_interfaces/tf2_msgs"
  "drgmm_interfaces=ros2_ws/src/drgmm_interfaces"
)
fixups="$repo/tools/cmake/venv_fixups.cmake"
reqs="$repo/requirements-ros-build.txt"
stamp="$venv/.drgmm-interfaces-built"

[[ -x "$py" ]] || { echo "build_interfaces: no python at $py" >&2; exit 1; }
command -v cmake >/dev/null || { echo "build_interfaces: cmake not found" >&2; exit 1; }

# Everything that decides the build result goes into the stamp.
pyver="$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
site="$venv/lib/python$pyver/site-packages"
compute_hash() {
  {
    # the ROS wheels it builds against (dist-info names carry the versions)
    ls "$site" | grep -E '^ros_.*\.dist-info$' || true
    cd "$repo"
    for entry in "${packages[@]}"; do
      find "${entry#*=}" -type f \( -name '*.msg' -o -name '*.srv' -o -name '*.action' \
           -o -name 'CMakeLists.txt' -o -name 'package.xml' \) | LC_ALL=C sort | xargs sha256sum
    done
    sha256sum tools/build_interfaces.sh tools/cmake/venv_fixups.cmake requirements-ros-build.txt
    echo "venv=$venv python=$pyver cmake=$(cmake --version | head -n1)"
  } | sha256sum | cut -d' ' -f1
}
inputs_hash="$(compute_hash)"

installed_ok() {
  [[ -f "$stamp" ]] && [[ "$(cat "$stamp")" == "$inputs_hash" ]] || return 1
  local entry name
  for entry in "${packages[@]}"; do
    name="${entry%%=*}"
    [[ -f "$site/$name/__init__.py" ]] \
      && [[ -f "$venv/lib/lib${name}__rosidl_typesupport_c.so" ]] \
      && [[ -f "$venv/share/$name/package.xml" ]] || return 1
  done
}
if [[ $clean -eq 0 ]] && installed_ok; then
  echo "interfaces (${packages[*]%%=*}): up to date in $venv"
  exit 0
fi

start=$(date +%s)
echo "interfaces: installing build wheels ($reqs)"
"$py" -m pip install --quiet --disable-pip-version-check -r "$reqs"

# Only the venv as ROS prefix: a sourced /opt/ros/... must not leak in.
export AMENT_PREFIX_PATH="$venv"
export CMAKE_PREFIX_PATH="$venv"
export PATH="$venv/bin:$PATH"
unset COLCON_PREFIX_PATH ROS_DISTRO PYTHONPATH || true
rm -f "$stamp"

# Configure, build and install one package ($1 = its name, $2 = its source dir).
build_one() {
  local name="$1" src="$2"
  local build_dir="$venv/.ros-build/$name"
  if [[ $clean -eq 1 ]]; then
    rm -rf "$build_dir"
  fi
  # Remove what the previous install put into the venv (a message that was
  # deleted or renamed must not linger).
  if [[ -f "$build_dir/install_manifest.txt" ]]; then
    while IFS= read -r f; do
      case "$f" in "$venv"/*) rm -f -- "$f" ;; esac
    done < "$build_dir/install_manifest.txt"
  fi
  # The directories that belong to this package alone.  A leftover empty
  # *.egg-info directory would make pip crash ("Invalid version: None").
  rm -rf "${site:?}/$name" "$site/$name"-*.egg-info "$venv/include/$name" "$venv/share/$name"

  local generator=()
  if command -v ninja >/dev/null; then generator=(-G Ninja); fi
  if [[ -f "$build_dir/CMakeCache.txt" ]]; then generator=(); fi  # keep the cached one

  echo "$name: building from $src"
  cmake -S "$src" -B "$build_dir" "${generator[@]}" \
    -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_INSTALL_PREFIX="$venv" \
    -DCMAKE_PROJECT_INCLUDE="$fixups" \
    -DPython3_EXECUTABLE="$py" \
    -DPython3_FIND_VIRTUALENV=ONLY \
    -DBUILD_TESTING=OFF \
    --log-level=WARNING
  cmake --build "$build_dir" --parallel "$(nproc 2>/dev/null || echo 2)"
  cmake --install "$build_dir" >/dev/null
}
for entry in "${packages[@]}"; do
  build_one "${entry%%=*}" "$repo/${entry#*=}"
done

# The generated packages must import in the venv (this also runs their typesupport).
"$py" -c "import drgmm_interfaces.msg as m, drgmm_interfaces.srv as s, drgmm_interfaces.action as a
m.Rollout(); m.Reward(); m.ModelUpdate(); m.Context(); s.SubmitReward.Request(); a.Act.Goal(); a.Act.Result()
import control_msgs.action as ca, control_msgs.msg as cm
ca.FollowJointTrajectory.Goal(); ca.FollowJointTrajectory.Result(); cm.JointTolerance(); cm.JointComponentTolerance()
ca.GripperCommand.Goal(); ca.GripperCommand.Result(); cm.GripperCommand()
import tf2_msgs.msg as tm
tm.TFMessage()"

# after the pip step, so that the installed build wheels are part of the hash
compute_hash > "$stamp"
echo "interfaces (${packages[*]%%=*}): built and installed into $venv in $(( $(date +%s) - start )) s"
