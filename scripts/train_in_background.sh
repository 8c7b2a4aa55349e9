#!/usr/bin/env bash
# Start a resumable training run in the background, the way the results in docs/RESULTS.md ran:
#   scripts/train_in_background.sh NAME MINUTES [extra `crossmap train` arguments]
# Logs go to artifacts/runs/NAME/{stdout,stderr}.log; rerun with --resume to continue a run.
set -euo pipefail
name=$1; minutes=$2; shift 2
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
jemalloc=/usr/lib/x86_64-linux-gnu/libjemalloc.so.2   # Debian libjemalloc2: 10-30 % faster here
[[ -f $jemalloc ]] && export LD_PRELOAD=$jemalloc
export OMP_NUM_THREADS=1 HF_HUB_OFFLINE=1
run="artifacts/runs/$name"
mkdir -p "$run"
cmd=(.venv/bin/crossmap train --world "${WORLD:-artifacts/world}" --config small --out "$run"
     --max-minutes "$minutes" --threads 1 --no-progress "$@")
echo "${cmd[*]}" >> "$run/command.txt"
setsid nohup "${cmd[@]}" > "$run/stdout.log" 2> "$run/stderr.log" &
echo "$!" > "$run/pid"
echo "started $name (pid $!): ${cmd[*]}"
