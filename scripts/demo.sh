#!/usr/bin/env bash
# Set up (idempotent) and run the demo on the embedded default world with the shipped model
# (crossmap_ros/crossmap_ros/weights/embedded; `--retrain` trains the demo's own). Extra arguments go to
# `crossmap demo`.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$REPO/scripts/setup.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
# DDS on 127.0.0.1 only (Fast DDS 2.x and 3.x read different names).
export FASTRTPS_DEFAULT_PROFILES_FILE="$REPO/crossmap_ros/config/fastdds_localhost.xml"
export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
exec "$REPO/.venv/bin/crossmap" demo "$@"
