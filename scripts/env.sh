# Source this (bash): the one environment of every shell, test and CI step.
#   - activates the project venv, sources the ros2_ws overlay;
#   - DDS discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST);
#   - a default ROS_DOMAIN_ID (tests set their own);
#   - the graph's Fast DDS discovery timing (src/mrdrive_common/config/fastdds_discovery.xml).
_mrdrive_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export MRDRIVE_ROOT="$_mrdrive_root"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
# faster participant discovery (the plant's duplicate guard waits for it)
export FASTDDS_DEFAULT_PROFILES_FILE="${FASTDDS_DEFAULT_PROFILES_FILE:-$_mrdrive_root/src/mrdrive_common/config/fastdds_discovery.xml}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
# shellcheck source=/dev/null
source "$_mrdrive_root/.venv/bin/activate"
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$_mrdrive_root/.venv:"*) ;;
  *) export AMENT_PREFIX_PATH="$_mrdrive_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
if [ -f "$_mrdrive_root/ros2_ws/install/local_setup.bash" ]; then
  _mrdrive_nounset=$(set -o | awk '$1=="nounset"{print $2}')
  set +u
  # shellcheck source=/dev/null
  source "$_mrdrive_root/ros2_ws/install/local_setup.bash"
  [ "$_mrdrive_nounset" = on ] && set -u
  unset _mrdrive_nounset
fi
# The command-line package (scripts/mrdrive_cli) is not a ROS package (scripts/mrdrive
# and the CLI's own tests run it from here; the launch library is the installed
# mrdrive_launch).
case ":${PYTHONPATH:-}:" in
  *":$_mrdrive_root/scripts:"*) ;;
  *) export PYTHONPATH="$_mrdrive_root/scripts${PYTHONPATH:+:$PYTHONPATH}" ;;
esac
unset _mrdrive_root
