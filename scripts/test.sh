#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite. Extra arguments go to pytest.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$REPO/scripts/setup.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
# The linter first (ruff.toml: pyflakes, syntax errors, bugbear); a finding fails the run.
(cd "$REPO" && "$REPO/.venv/bin/ruff" check --quiet) || { echo "ruff found the problems above" >&2; exit 1; }
cd "$REPO/crossmap_ros"
exec "$REPO/.venv/bin/python" -m pytest test "$@"
