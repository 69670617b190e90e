# rosdep keys the flexlink packages declare that the default rosdep sources (rosdistro's
# rosdep/python.yaml) may not define: a system package where Debian/Ubuntu have one, else pip.
# Register once on a ROS machine (README "Packages"):
#   echo "yaml file://$PWD/rosdep/flexlink.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-flexlink.list
#   rosdep update && rosdep install --from-paths src --ignore-src -y
# tests/workspace/test_package_deps.py checks that every third-party key of a package.xml is
# either here or one of the default sources' own (python3-numpy, -scipy, -yaml, -matplotlib).
python3-rich:
  debian: [python3-rich]
  ubuntu: [python3-rich]
python3-websockets:
  debian: [python3-websockets]
  ubuntu: [python3-websockets]
python3-distributed:
  debian: [python3-distributed]
  ubuntu: [python3-distributed]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-numba:
  debian: [python3-numba]
  ubuntu: [python3-numba]
python3-control-pip:
  debian:
    pip:
      packages: [control]
  ubuntu:
    pip:
      packages: [control]
