# shellcheck shell=bash
# The environment every command, test and demo of this workspace runs in.
# Source it from bash (scripts/with_ros_env does, then runs a command in it):
#   - DDS discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST);
#   - ROS_DOMAIN_ID is one no other run on this machine holds (a flock in
#     ${TMPDIR:-/tmp}/surveillance-ros-domains, held on file descriptor 9 for as long
#     as this shell or anything it execs lives);
#   - ROS_LOG_DIR lies inside this run's folder (SURVEILLANCE_RUN_DIR);
#   - AMENT_PREFIX_PATH holds the workspace's install prefixes, then the venv (wheels)
#     or the sourced /opt/ros/jazzy (never both).

_sv_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export SURVEILLANCE_WS="$_sv_root"

if [ ! -x "$_sv_root/.venv/bin/python" ]; then
  echo "ros_env.sh: no virtual environment at $_sv_root/.venv; run 'make venv' first" >&2
  return 2 2>/dev/null || exit 2
fi
export VIRTUAL_ENV="$_sv_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_STATIC_PEERS ROS_LOCALHOST_ONLY

# One DDS domain per run: the first free one in 1..101, starting from a random place.
_sv_lockdir="${TMPDIR:-/tmp}/surveillance-ros-domains"
mkdir -p "$_sv_lockdir"
_sv_domain=""
_sv_start=$(( RANDOM % 101 ))
for _sv_i in $(seq 0 100); do
  _sv_id=$(( (_sv_start + _sv_i) % 101 + 1 ))
  exec 9>"$_sv_lockdir/$_sv_id.lock"
  if flock -n 9; then _sv_domain=$_sv_id; break; fi
done
if [ -z "$_sv_domain" ]; then
  echo "ros_env.sh: every ROS_DOMAIN_ID in 1..101 is held by another run" >&2
  return 2 2>/dev/null || exit 2
fi
export ROS_DOMAIN_ID="$_sv_domain"
export SURVEILLANCE_DOMAIN_LOCK_DIR="$_sv_lockdir"

export SURVEILLANCE_RUN_DIR="${SURVEILLANCE_RUN_DIR:-$_sv_root/.run/$(date +%Y%m%d-%H%M%S)-$$}"
mkdir -p "$SURVEILLANCE_RUN_DIR"
export ROS_LOG_DIR="$SURVEILLANCE_RUN_DIR/ros_log"

_sv_prefixes=""
for _sv_pkg in "$_sv_root"/install/*/; do
  [ -d "$_sv_pkg/share/ament_index" ] && _sv_prefixes="${_sv_prefixes:+$_sv_prefixes:}${_sv_pkg%/}"
done
if [ "$(cat "$VIRTUAL_ENV/ros-mode" 2>/dev/null)" = system ]; then
  _sv_base="${AMENT_PREFIX_PATH:-}"
else
  _sv_base="$VIRTUAL_ENV"
  # The wheels' .pth hook (ros_wheels_bootstrapper) re-executes every Python process
  # with LD_LIBRARY_PATH set unless _ROS_WHEELS_BOOTSTRAP_COMPLETE is: a second start of
  # the interpreter, about 0.05-0.1 s a process here. Take the path it computes once
  # (a Python started here is re-executed with it) and mark it done for every process.
  if [ -z "${_ROS_WHEELS_BOOTSTRAP_COMPLETE:-}" ]; then
    _sv_ld=$("$VIRTUAL_ENV/bin/python" -c 'import os; print(os.environ.get("LD_LIBRARY_PATH", ""))')
    export LD_LIBRARY_PATH="$_sv_ld"
    export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
  fi
fi
export AMENT_PREFIX_PATH="${_sv_prefixes:+$_sv_prefixes:}$_sv_base"
export PYTHONUNBUFFERED=1

unset _sv_ld _sv_root _sv_lockdir _sv_domain _sv_start _sv_i _sv_id _sv_prefixes _sv_pkg _sv_base
