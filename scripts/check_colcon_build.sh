#!/usr/bin/env bash
# Check that ahbm_ros builds as an ament_python package with colcon, without a ROS install:
# colcon and ament_package come from PyPI into a throw-away venv, the package is built in a
# throw-away workspace, and the ament layout `ros2 run` relies on is checked.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
python3 -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install -q colcon-common-extensions colcon-ros ros-jazzy-ament-package \
    2>&1 | grep -v "^WARNING: Location" || true
mkdir -p "$tmp/ws/src"
git clone -q "$repo" "$tmp/ws/src/ahbm_ros"
(cd "$tmp/ws" && "$tmp/venv/bin/colcon" build --packages-select ahbm_ros >/dev/null 2>&1)
prefix="$tmp/ws/install/ahbm_ros"
for exe in ahbm vehicle_source joint_sensor postural_controller passive_controller \
           occupant_plant recorder; do
  test -x "$prefix/lib/ahbm_ros/$exe" || { echo "missing lib/ahbm_ros/$exe"; exit 1; }
done
test -f "$prefix/share/ament_index/resource_index/packages/ahbm_ros"
test -f "$prefix/share/ahbm_ros/package.xml"
test -f "$prefix/share/ahbm_ros/config/ahbm_control.yaml"
test -f "$prefix/share/ahbm_ros/config/scenarios/aeb_driver_standard.yaml"
test -f "$prefix/share/ahbm_ros/bags/aeb_11mps2/metadata.yaml"
echo "colcon build: ok (executables in lib/ahbm_ros, config, bags and launch in share/ahbm_ros)"
