#!/usr/bin/env bash
# Run every test suite under test/ in the built environment, DDS traffic kept on this machine.
# Two pytest-xdist workers (FRICTION_TEST_WORKERS; 0 runs in this process), a test file to a worker
# (its module fixtures are built once), each worker on a DDS domain of its own (test/conftest.py).
set -euo pipefail
source "$(dirname "$0")/local_graph.sh" 73
export ROS_DOMAIN_ID="${FRICTION_TEST_DOMAIN_ID:-73}"   # a test-specific domain, whatever the shell had
export PYTHONDONTWRITEBYTECODE=1
exec python -m pytest test -p no:cacheprovider -q -rfE -n "${FRICTION_TEST_WORKERS:-2}" --dist loadfile "$@"
