#!/usr/bin/env bash
# lab.sh BIN_DIR TABLE IMU PLAN RUN_DIR: a rate test on a table and an instrument on serial
# ports, and its calibration.
#
# gyro-capture records the instrument (IMU, WitMotion frames) into RUN_DIR/raw.csv while
# turntable-step drives the table (TABLE, reference protocol) through PLAN and logs the
# plateaus into RUN_DIR/events.ndjson; both stamp with this host's clock. When the plan ends
# (or fails: the table is then commanded to STOP by turntable-step itself) the capture is
# ended with SIGTERM, which flushes it. On a terminal, turntable-step draws its progress there. Then gyro-fitk fits RUN_DIR/cal.json and writes the
# report and the errors figure. FITK_ARGS, if set, is passed on to gyro-fitk (a datasheet scale
# and offset for the report's "before" columns, say). Last, the paper's on-line part: with the
# table at rest, LIVE_S seconds (default 10; 0 leaves it out) of the live stream
# gyro-capture | gyro-apply | gyro-attitude, corrected with the new calibration and started
# from the attitude of its first 2 s, go to RUN_DIR/live.csv, and four records a second (time,
# corrected rates, pitch, roll, heading) to the terminal. The attitude integrates with the
# instrument's sampling interval, LIVE_RATE_HZ (default 200), since frames that arrive together
# share one host time.
#
# Needs: bash and the built programs in BIN_DIR; read and write access to both ports.
set -euo pipefail

bin=$(cd "${1:?usage: lab.sh BIN_DIR TABLE IMU PLAN RUN_DIR}" && pwd)
table=${2:?TABLE port}
imu=${3:?IMU port}
plan=${4:?PLAN file}
run=${5:?RUN_DIR}
export PATH="$bin:$PATH"
mkdir -p "$run"

gyro-capture --port "$imu" > "$run/raw.csv" 2> "$run/capture.log" &
capture=$!
# Give the capture its port before the table moves; stop it however this script ends.
trap 'kill -TERM $capture 2>/dev/null || true' EXIT
sleep 0.5
status=0
if [ -t 2 ]; then
    # On a terminal the table's progress (plateau, rate, time left) is drawn as the run goes,
    # and its messages are shown there rather than kept in turntable.log.
    turntable-step --port "$table" --plan "$plan" > "$run/events.ndjson" || status=$?
else
    turntable-step --port "$table" --plan "$plan" > "$run/events.ndjson" 2> "$run/turntable.log" || status=$?
fi
sleep 0.3
kill -TERM $capture 2>/dev/null || true
wait $capture || true
trap - EXIT
cat "$run/capture.log" >&2
if [ -f "$run/turntable.log" ]; then cat "$run/turntable.log" >&2; fi
if [ "$status" -ne 0 ]; then
    echo "lab.sh: turntable-step failed (exit $status); the recording is kept in $run" >&2
    exit "$status"
fi
# shellcheck disable=SC2086 # FITK_ARGS is a list of flags
gyro-fitk --events "$run/events.ndjson" --trim-s 0.1 --report "$run/report.md" --plot "$run/table1.svg" \
    ${FITK_ARGS:-} "$run/raw.csv" > "$run/cal.json"
echo "lab.sh: calibration in $run/cal.json, report in $run/report.md" >&2
live_s=${LIVE_S:-10}
if [ "$live_s" != 0 ]; then
    echo "lab.sh: ${live_s} s of live corrected rates and attitude (t gx gy gz pitch roll heading):" >&2
    gyro-capture --port "$imu" --duration "$live_s" 2>> "$run/capture.log" \
        | gyro-apply --cal "$run/cal.json" \
        | gyro-attitude --init-s 2 --method exact --sample-rate-hz "${LIVE_RATE_HZ:-200}" \
        | tee "$run/live.csv" | awk -F, 'NR % 50 == 2 { print $1, $2, $3, $4, $(NF-2), $(NF-1), $NF }' >&2
fi
