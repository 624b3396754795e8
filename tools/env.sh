# Source this to enter the built environment: project venv + colcon workspace (install/).
# Used by the Makefile, ./run and the tests; never needed on a car with an apt ROS 2 install.
_friction_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export VIRTUAL_ENV="$_friction_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export COLCON_HOME="$_friction_root/.colcon"
if [ -f "$_friction_root/install/setup.bash" ]; then
  # install/setup.bash is not `set -u` safe: callers source this file with +u.
  # shellcheck disable=SC1091
  source "$_friction_root/install/setup.bash"
fi
unset _friction_root
