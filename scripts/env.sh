# Source this to use the flexlink workspace in a shell:  source scripts/env.sh
# (The Makefile does it for every target.) Works with the pip wheels in .venv and with a
# system ROS 2 Jazzy in /opt/ros/jazzy.
_flexlink_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
if [ -f "${FLEXLINK_ROS_SYSTEM:-/opt/ros/jazzy}/setup.bash" ] && \
   [ "$(cat "$_flexlink_root/.venv/.flexlink-system-ros" 2>/dev/null)" = 1 ]; then
  # shellcheck disable=SC1091
  . "${FLEXLINK_ROS_SYSTEM:-/opt/ros/jazzy}/setup.bash"
fi
# shellcheck disable=SC1091
. "$_flexlink_root/.venv/bin/activate"
export ROS_VERSION=2 ROS_PYTHON_VERSION=3 ROS_DISTRO=jazzy
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
case ":${AMENT_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *)
  export AMENT_PREFIX_PATH=$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH} ;; esac
case ":${CMAKE_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *)
  export CMAKE_PREFIX_PATH=$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH} ;; esac
# The library path the wheels' bootstrapper .pth would compute; set here so Python does not
# re-exec itself at start-up and so that child processes inherit it.
case ":${LD_LIBRARY_PATH:-}:" in *":$VIRTUAL_ENV/lib:"*) ;; *)
  _ld=$VIRTUAL_ENV/lib
  for _d in "$VIRTUAL_ENV"/lib/python3.11/site-packages/ros_*.libs; do [ -d "$_d" ] && _ld=$_ld:$_d; done
  export LD_LIBRARY_PATH=$_ld${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
  unset _ld _d ;; esac
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export PYTHONUNBUFFERED=1
if [ -z "${FLEXLINK_ENV_NO_INSTALL:-}" ] && [ -f "$_flexlink_root/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  . "$_flexlink_root/install/setup.bash"
fi
# The `flexlink` command line: ament_python puts console scripts in lib/<pkg>/ (for `ros2 run`);
# put this one on PATH too.
case ":$PATH:" in *":$_flexlink_root/install/flexlink_bringup/lib/flexlink_bringup:"*) ;; *)
  export PATH=$_flexlink_root/install/flexlink_bringup/lib/flexlink_bringup:$PATH ;; esac
export FLEXLINK_ROOT=$_flexlink_root
unset _flexlink_root
