#!/usr/bin/env bash
# The demo (the README's demo command): set up when needed, then run the ring pipeline
# (ring_node with the grip preset -> estimator) and compare estimate with truth.
# Extra arguments go to scripts/demo.py (see --help).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
# The demo's nodes talk on a private domain, localhost only, with logs kept apart.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 90) + 110 ))}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$ROOT/log/ros}"
exec python scripts/demo.py "$@"
