#!/usr/bin/env bash
# Golden cases across programs, after Miller's regression folders.
#
#   pipelines/golden.sh check  BIN_DIR   run every case, compare with its reviewed output
#   pipelines/golden.sh update BIN_DIR   rewrite the outputs (review them with `git diff`)
#
# A case is a folder testdata/golden/NAME/ with `cmd` (one shell line, run from the repository
# root with BIN_DIR first on PATH), `expout` (its stdout) and, optionally, `experr` (its stderr)
# and `expcode` (its exit code, 0 when absent). Needs: bash, diff, the built programs.
set -euo pipefail

mode=${1:?usage: golden.sh check|update BIN_DIR}
bin_dir=$(cd "${2:?usage: golden.sh check|update BIN_DIR}" && pwd)
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
export PATH="$bin_dir:$PATH"

passed=0
failed=0
for case_dir in testdata/golden/*/; do
    name=$(basename "$case_dir")
    [ -f "$case_dir/cmd" ] || continue
    out=$(mktemp) err=$(mktemp)
    set +e
    bash -c "$(cat "$case_dir/cmd")" >"$out" 2>"$err"
    code=$?
    set -e
    if [ "$mode" = update ]; then
        cp "$out" "$case_dir/expout"
        if [ -s "$err" ]; then cp "$err" "$case_dir/experr"; else rm -f "$case_dir/experr"; fi
        if [ "$code" -ne 0 ]; then echo "$code" >"$case_dir/expcode"; else rm -f "$case_dir/expcode"; fi
        echo "updated $name"
    else
        want_code=0
        [ -f "$case_dir/expcode" ] && want_code=$(cat "$case_dir/expcode")
        want_err=/dev/null
        [ -f "$case_dir/experr" ] && want_err="$case_dir/experr"
        if [ "$code" = "$want_code" ] && diff -q "$case_dir/expout" "$out" >/dev/null && diff -q "$want_err" "$err" >/dev/null; then
            passed=$((passed + 1))
        else
            failed=$((failed + 1))
            echo "golden case $name FAILED (exit $code, want $want_code)"
            diff -u "$case_dir/expout" "$out" | head -20 || true
            diff -u "$want_err" "$err" | head -10 || true
        fi
    fi
    rm -f "$out" "$err"
done
if [ "$mode" = check ]; then
    echo "golden: $passed passed, $failed failed"
    [ "$failed" -eq 0 ]
fi
