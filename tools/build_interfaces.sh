#!/usr/bin/env bash
# Build the ROS 2 interface package ros2_ws/src/drgmm_interfaces with plain
# CMake against the ROS 2 Jazzy wheels of a venv, and install it INTO that venv
# (the venv is the ROS prefix of the wheels: <venv>/share, <venv>/lib,
# <venv>/include, <venv>/lib/pythonX.Y/site-packages).
#
#   tools/build_interfaces.sh [VENV]        (default: .venv next to tools/)
#   tools/build_interfaces.sh --clean [VENV]  (fresh build directory)
#
# Idempotent: when the sources, this script, the CMake fixups and the pinned
# build wheels are unchanged since the last successful install, it exits at once.
#
# After it, `VENV/bin/python -c "import drgmm_interfaces.msg"` works with no
# environment set by hand: the libraries go to VENV/lib, which the wheels'
# ros_wheels_bootstrapper (a .pth hook run by every venv python) puts on
# LD_LIBRARY_PATH before re-executing the interpreter, exactly as for the
# wheels' own message packages.
#
# On a regular ROS 2 install use colcon instead; the package is a standard
# ament_cmake one and needs none of this.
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
pkg_src="$repo/ros2_ws/src/drgmm_interfaces"
fixups="$repo/tools/cmake/venv_fixups.cmake"
reqs="$repo/requirements-ros-build.txt"
build_dir="$venv/.ros-build/drgmm_interfaces"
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
    find ros2_ws/src/drgmm_interfaces -type f \( -name '*.msg' -o -name '*.srv' -o -name '*.action' \
         -o -name 'CMakeLists.txt' -o -name 'package.xml' \) | LC_ALL=C sort | xargs sha256sum
    sha256sum tools/build_interfaces.sh tools/cmake/venv_fixups.cmake requirements-ros-build.txt
    echo "venv=$venv python=$pyver cmake=$(cmake --version | head -n1)"
  } | sha256sum | cut -d' ' -f1
}
inputs_hash="$(compute_hash)"

installed_ok() {
  [[ -f "$stamp" ]] && [[ "$(cat "$stamp")" == "$inputs_hash" ]] \
    && [[ -f "$site/drgmm_interfaces/msg/__init__.py" ]] \
    && [[ -f "$venv/lib/libdrgmm_interfaces__rosidl_typesupport_c.so" ]] \
    && [[ -f "$venv/share/drgmm_interfaces/package.xml" ]]
}
if [[ $clean -eq 0 ]] && installed_ok; then
  echo "drgmm_interfaces: up to date in $venv"
  exit 0
fi

start=$(date +%s)
echo "drgmm_interfaces: installing build wheels ($reqs)"
"$py" -m pip install --quiet --disable-pip-version-check -r "$reqs"

# Only the venv as ROS prefix: a sourced /opt/ros/... must not leak in.
export AMENT_PREFIX_PATH="$venv"
export CMAKE_PREFIX_PATH="$venv"
export PATH="$venv/bin:$PATH"
unset COLCON_PREFIX_PATH ROS_DISTRO PYTHONPATH || true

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
rm -rf "$site/drgmm_interfaces" "$site"/drgmm_interfaces-*.egg-info \
       "$venv/include/drgmm_interfaces" "$venv/share/drgmm_interfaces"
rm -f "$stamp"

generator=()
if command -v ninja >/dev/null; then generator=(-G Ninja); fi
if [[ -f "$build_dir/CMakeCache.txt" ]]; then generator=(); fi  # keep the cached one

cmake -S "$pkg_src" -B "$build_dir" "${generator[@]}" \
  -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_INSTALL_PREFIX="$venv" \
  -DCMAKE_PROJECT_INCLUDE="$fixups" \
  -DPython3_EXECUTABLE="$py" \
  -DPython3_FIND_VIRTUALENV=ONLY \
  -DBUILD_TESTING=OFF \
  --log-level=WARNING
cmake --build "$build_dir" --parallel "$(nproc 2>/dev/null || echo 2)"
cmake --install "$build_dir" >/dev/null

# The generated package must import in the venv (this also runs its typesupport).
"$py" -c "import drgmm_interfaces.msg as m, drgmm_interfaces.srv as s, drgmm_interfaces.action as a
m.Rollout(); m.Reward(); m.ModelUpdate(); m.Context(); s.SubmitReward.Request(); a.Act.Goal(); a.Act.Result()"

# after the pip step, so that the installed build wheels are part of the hash
compute_hash > "$stamp"
echo "drgmm_interfaces: built and installed into $venv in $(( $(date +%s) - start )) s"
