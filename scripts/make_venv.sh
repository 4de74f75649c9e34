#!/usr/bin/env bash
# Create .venv at the workspace root and install requirements.txt into it.
#   make_venv.sh wheels   ROS 2 Jazzy from PyPI wheels (no ROS installation sourced)
#   make_venv.sh system   a sourced /opt/ros/jazzy provides ROS 2; the venv sees its
#                         packages (--system-site-packages) and installs the rest only
# A venv made in one mode is never reused in the other: the two must not mix.
set -euo pipefail
mode=${1:?usage: make_venv.sh wheels|system}
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$root/.venv"
python=${PYTHON:-python3}

if [ -f "$venv/ros-mode" ] && [ "$(cat "$venv/ros-mode")" != "$mode" ]; then
  echo "make_venv.sh: .venv was made for ROS 2 from '$(cat "$venv/ros-mode")', but this shell asks for '$mode'" \
       "(ROS_DISTRO=${ROS_DISTRO:-unset}); the two must not mix: run 'make distclean' first" >&2
  exit 2
fi

if [ ! -x "$venv/bin/python" ]; then
  echo "== creating $venv ($mode)"
  if [ "$mode" = system ]; then
    "$python" -m venv --system-site-packages "$venv"
  else
    "$python" -m venv "$venv"
  fi
fi
touch "$venv/COLCON_IGNORE"

req="$root/requirements.txt"
if [ "$mode" = system ]; then
  req="$venv/requirements-system.txt"
  grep -v '^ros-jazzy-' "$root/requirements.txt" > "$req"
fi
echo "== installing $(grep -cv '^\s*\(#\|$\)' "$req") pinned requirements"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req"
echo "$mode" > "$venv/ros-mode"
