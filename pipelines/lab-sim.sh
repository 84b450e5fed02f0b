#!/usr/bin/env bash
# lab-sim.sh BIN_DIR [RUN_DIR]: the whole serial-port rate test against the simulator.
#
# gyro-sim serves a table and an instrument on two pseudo-terminals at ten times real time
# (testdata/sim/paper.toml), and lab.sh records the Table 1 rates about all three axes
# (testdata/sim/table1-plan-fast.toml) into RUN_DIR: raw.csv, events.ndjson, the simulator's
# truth.csv and commands.ndjson, then the calibration. Clocks: capture and events are both on
# this host's clock; the table and the instrument run ten times faster on the simulator's, so
# a plan's one-second dwell is ten seconds on the table (truth.csv has both times). Then 3 s
# (LIVE_S) of the live corrected stream, live.csv; its attitude integrates host-clock time, so
# at ten times real time it turns a tenth as far as the table. Under a minute on this machine.
#
# Needs: bash and the built programs in BIN_DIR.
set -euo pipefail

bin=$(cd "${1:?usage: lab-sim.sh BIN_DIR [RUN_DIR]}" && pwd)
root=$(cd "$(dirname "$0")/.." && pwd)
run=${2:-$root/runs/lab-sim-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$run"
"$bin/gyro-sim" serve --config "$root/testdata/sim/paper.toml" --speed 10 \
    --table-link "$run/table.port" --imu-link "$run/imu.port" \
    --log "$run/commands.ndjson" --truth "$run/truth.csv" 2> "$run/sim.log" &
sim=$!
trap 'kill -TERM $sim 2>/dev/null || true' EXIT
for _ in $(seq 100); do
    [ -e "$run/table.port" ] && [ -e "$run/imu.port" ] && break
    sleep 0.05
done
start=$(date +%s)
FITK_ARGS="--nominal-scale 18.2,50.5,18.2 --nominal-offset=-12,90,-55.8" LIVE_S=${LIVE_S:-3} \
    bash "$root/pipelines/lab.sh" "$bin" "$run/table.port" "$run/imu.port" "$root/testdata/sim/table1-plan-fast.toml" "$run"
kill -TERM $sim 2>/dev/null || true
wait $sim || true
trap - EXIT
echo "lab-sim.sh: done in $(( $(date +%s) - start )) s; run folder $run" >&2
