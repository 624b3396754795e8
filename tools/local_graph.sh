# Sourced by tools/test.sh, demo.sh and bench.sh (after `set -euo pipefail`): cd to the project,
# enter the built environment and keep every DDS packet on this machine, on the domain id given
# as the first argument unless ROS_DOMAIN_ID is set.
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
set +u
source "$root/tools/env.sh"
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$1}"
