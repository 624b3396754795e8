#!/usr/bin/env bash
# The demo: what the system does on the bundled bags (README "make demo").
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
set +u
source "$root/tools/env.sh"
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
shopt -s nullglob
bags=(bags/*/)
if [ ${#bags[@]} -eq 0 ]; then
  echo "demo: no bags in bags/ yet"
  exit 0
fi
for bag in "${bags[@]}"; do
  ./run friction_fusion bag_info "$bag"
done
