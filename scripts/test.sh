#!/usr/bin/env bash
# Run every test of the workspace (the README's test command). Performs the set-up when
# needed (scripts/setup.sh is idempotent), then runs pytest over all packages with an
# isolated ROS domain and log directory (see conftest.py). Extra arguments go to pytest.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
set +e
python -m pytest "$@"
rc=$?
set -e
if [ $rc -eq 5 ]; then
  # pytest's "no tests collected": for this workspace that means a broken layout or
  # filter, never success.
  echo "test.sh: pytest collected no tests; treating that as a failure" >&2
  exit 1
fi
exit $rc
