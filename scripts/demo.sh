#!/usr/bin/env bash
# Set up (idempotent) and run the demo on the embedded default world. Extra arguments go to
# `crossmap demo`.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$REPO/scripts/setup.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
exec "$REPO/.venv/bin/crossmap" demo "$@"
