#!/usr/bin/env bash
# Run every test suite under test/ in the built environment, DDS traffic kept on this machine.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
set +u
source "$root/tools/env.sh"
set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${FRICTION_TEST_DOMAIN_ID:-73}"
export PYTHONDONTWRITEBYTECODE=1
exec python -m pytest test -p no:cacheprovider -q -rfE "$@"
