#!/usr/bin/env bash
# Runs one fuzz target for a given time and prints its figures as a BENCHMARKS.md table row:
#   fuzz/run.sh TARGET SECONDS          (targets of fuzz/: mcap_read bag_recover cdr_decode
#                                        msgdef_parse params_load setup_load input_csv)
#   fuzz/run.sh TARGET SECONDS hw       (targets of nodes/hw_bridge/fuzz: frame_decoder
#                                        frame_payload)
# Needs a nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`); run fuzz/seed.sh first.
# libFuzzer's limits: 10 s per input (a hang), 2 GB RSS, and any single allocation over 256 MB
# counts as a crash (an allocation sized by a hostile length field). Crashes land in
# <fuzz dir>/artifacts/TARGET; the full log in <fuzz dir>/logs/TARGET-<date>.log.
set -euo pipefail
cd "$(dirname "$0")/.."
target=$1
seconds=$2
dir=fuzz
features=()
case "$target" in
    setup_load | input_csv) features=(--features balancebot) ;;
esac
if [ "${3:-}" = hw ]; then
    dir=nodes/hw_bridge/fuzz
fi
mkdir -p "$dir/logs" "$dir/corpus/$target"
log="$dir/logs/$target-$(date +%Y%m%dT%H%M%S).log"
started=$(date +%s)
status=0
(cd "$dir" && cargo +nightly fuzz run "${features[@]}" "$target" "corpus/$target" -- \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=256 \
    -print_final_stats=1) > "$log" 2>&1 || status=$?
elapsed=$(( $(date +%s) - started ))
execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
peak=$(grep -o 'stat::peak_rss_mb: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
last=$(grep -E '^#[0-9]+' "$log" | tail -1)
cov=$(echo "$last" | grep -o 'cov: [0-9]*' | grep -o '[0-9]*' || echo '?')
ft=$(echo "$last" | grep -o 'ft: [0-9]*' | grep -o '[0-9]*' || echo '?')
files=$(ls "$dir/corpus/$target" | wc -l)
bytes=$(cat "$dir/corpus/$target"/* 2>/dev/null | wc -c)
crashes=$(ls "$dir/artifacts/$target" 2>/dev/null | wc -l)
result=ok
if [ "$status" != 0 ]; then
    result="stopped (exit $status): $(grep -m1 -E 'panicked at|ERROR: libFuzzer|ERROR: AddressSanitizer' "$log" || true)"
fi
printf '| %s | %s | %s s | %s | %s edges, %s features | %s files, %s KB | %s | %s |\n' \
    "$target" "$execs" "$elapsed" "$(( execs / (elapsed > 0 ? elapsed : 1) ))/s" "$cov" "$ft" \
    "$files" "$(( bytes / 1024 ))" "$crashes" "$result"
echo "log: $log, peak RSS ${peak} MB" >&2
