# StyleG1 environment: source it (every make target and entry script does).
# Keeps DDS on loopback and gives each shell its own ROS domain unless one is set.
_styleg1_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export STYLEG1_ROOT="$_styleg1_root"
export STYLEG1_DATA="${STYLEG1_DATA:-$(cd "$_styleg1_root/.." && pwd)/shared/data}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# Domain 0..101 are the usable ones; derive one from the PID unless the caller chose (STYLEG1_DOMAIN_AUTO
# tells the test suite it may replace a derived one by a domain it has claimed, tests/conftest.py).
# A derived domain is claimed with a lock held for the life of this shell, so two shells (or a shell and a
# test run, which claims its own the same way) never share one: a node left over in a shared domain answers
# the other graph's requests.
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  _d0=$(( $$ % 90 ))
  for _k in $(seq 0 89); do
    _d=$(( (_d0 + _k) % 90 + 10 ))
    if command -v flock >/dev/null 2>&1; then
      exec {_styleg1_domain_fd}>"${TMPDIR:-/tmp}/styleg1-ros-domain-$_d.lock" || continue
      if flock -n "$_styleg1_domain_fd"; then break; fi
      exec {_styleg1_domain_fd}>&-
    else
      break
    fi
  done
  export ROS_DOMAIN_ID="$_d"
  export STYLEG1_DOMAIN_AUTO=1
  unset _d0 _k _d
fi
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export PYTHONUNBUFFERED=1
# offscreen MuJoCo rendering through Mesa EGL (no GPU, no display); must be set before mujoco is imported
export MUJOCO_GL="${MUJOCO_GL:-egl}"
if [ -f "$_styleg1_root/.venv/bin/activate" ]; then
  # shellcheck disable=SC1091
  . "$_styleg1_root/.venv/bin/activate"
fi
if [ -f "$_styleg1_root/ros2_ws/install/local_setup.bash" ]; then
  # shellcheck disable=SC1091
  . "$_styleg1_root/ros2_ws/install/local_setup.bash"
fi
# The pure-Python packages are used from their sources, so edits need no rebuild.
for _pkg in "$_styleg1_root"/ros2_ws/src/*/; do
  if [ -f "$_pkg/setup.py" ]; then
    case ":${PYTHONPATH:-}:" in *":${_pkg%/}:"*) ;; *) export PYTHONPATH="${_pkg%/}${PYTHONPATH:+:$PYTHONPATH}";; esac
  fi
done
case ":${PYTHONPATH:-}:" in *":$_styleg1_root:"*) ;; *) export PYTHONPATH="$_styleg1_root:$PYTHONPATH";; esac
unset _pkg _styleg1_root
