#!/usr/bin/env bash
# The project's test command (what `make test` and CI run): lint, then every package's tests and the
# graph tests under test/, against the built workspace. Extra arguments go to pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
source tools/env.sh
echo "== ruff"
ruff check --no-cache .
packages=(create_base whisker_driver whisker_fsm whisker_slam whisker_templates)
src_path="$(IFS=:; echo "${packages[*]/#/$root/}")"
export PYTHONPATH="$src_path:$root/tools/ros2_fallback${PYTHONPATH:+:$PYTHONPATH}"
# DDS tests pick their own domain ids; keep every test on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
test_dirs=()
for p in "${packages[@]}"; do
  [ -d "$p/test" ] && test_dirs+=("$p/test")
done
test_dirs+=(test tools/ros2_fallback/test)
echo "== docs/parameters.md matches the nodes' declared parameters"
python tools/param_tables.py --check
echo "== pytest"
python -m pytest -q -p no:cacheprovider "${test_dirs[@]}" "$@"
