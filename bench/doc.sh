#!/usr/bin/env bash
# doc.sh BENCH_OUTPUT: docs/benchmarks.md, on stdout, from the output of one run of
# gyrocal-bench (make bench writes it; nothing in the page is copied by hand).
#
# Each bench's output begins with a line `== NAME`; it becomes a section with the bench's
# description, its figures as printed, and the command that runs it alone.
set -euo pipefail
out=${1:?usage: doc.sh BENCH_OUTPUT}
root=$(cd "$(dirname "$0")/.." && pwd)
commit=$(git -C "$root" rev-parse --short HEAD 2>/dev/null || echo "not a git checkout")
dirty=$(git -C "$root" status --porcelain 2>/dev/null | grep -v " docs/benchmarks.md" | grep -q . && echo " with uncommitted changes" || true)
cpu=$(awk -F': ' '/^model name/ { print $2; exit }' /proc/cpuinfo 2>/dev/null || true)

cat <<HEAD
# Benchmarks

Written by \`make bench\` on $(date -u +%Y-%m-%d) from commit $commit$dirty: release build,
$(nproc) cores${cpu:+ ($cpu)}, $(rustc --version 2>/dev/null || echo "rustc"). The next \`make bench\`
replaces this page; do not edit it by hand.

Every speed is measured against a baseline in the same run, so that a machine shared with
other work moves both alike: the streaming stages against \`csv-passthrough\` (the csv crate
reading every record and writing it back, the least a CSV-to-CSV stage can do), each the best
of several runs made in alternation with the baseline's. On a shared machine figures move by
10 to 20 % between runs; a target within that spread is met only as far as the spread allows.
Peak memory is the child's largest resident set as the kernel reports it.
HEAD

describe() {
    case $1 in
    stages) echo "The streaming programs on generated recordings of 10 columns (1 M and 4 M rows by default). ratio: rows a second over the baseline's (target at least 0.6; 0.5 for --fusion). A constant peak memory at both sizes shows a stage that streams." ;;
    decode) echo "gyro-capture decoding a recorded stream of WitMotion frames replayed from a file (target at least 50 MB/s)." ;;
    fitk) echo "gyro-fitk's rate-test fit on a 1 kHz recording of the Table 1 plan (target under 1 s)." ;;
    magfit) echo "gyro-magfit with --fit auto (three fits) on a million samples (target under 1 s)." ;;
    multipos) echo "gyro-fitk multi-position on imu_tk's Xsens recording (target under 0.5 s)." ;;
    thermal) echo "gyro-fitk thermal on a two-hour ramp at 100 Hz, and gyro-apply with and without the temperature part (target within 10 %)." ;;
    allan) echo "gyro-allan on 10 million samples of three axes: reading against analysing (target: analysis under the read's time), and memory a sample (target near 24 bytes)." ;;
    bag) echo "gyro-bag on ROS 1 and MCAP recordings made at bench time, records to /dev/null (target at least 200 MB/s), and Python's rosbags on the same bag where it is installed." ;;
    import) echo "gyro-import on a PX4 ULog and an ArduPilot DataFlash log made at bench time, laid out as flights log them (the IMU a sixth of a ULog's bytes), records to /dev/null (target at least 200 MB/s), and pyulog and pymavlink on the same files where they are installed." ;;
    *) echo "" ;;
    esac
}

awk '/^== [a-z]+$/ { print; next } { print }' "$out" | {
    name=
    while IFS= read -r line; do
        if [[ $line =~ ^==\ ([a-z]+)$ ]]; then
            [ -n "$name" ] && printf '```\n\n'
            name=${BASH_REMATCH[1]}
            printf '\n## %s\n\n%s\n\n' "$name" "$(describe "$name")"
            printf 'Alone: `make release && target/release/gyrocal-bench target/release %s`\n\n```\n' "$name"
            continue
        fi
        [ -z "$name" ] && continue
        printf '%s\n' "$line"
    done
    [ -n "$name" ] && printf '```\n'
}
