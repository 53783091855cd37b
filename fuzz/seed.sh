#!/usr/bin/env bash
# Builds the starting corpora of the fuzz targets in fuzz/corpus/<target> (git-ignored) from the
# repository: rosbag2's own bags (tests/fixtures/rosbag2-jazzy), bags and CSVs that
# `balancebot sim` writes, the parameter files in config/, and the committed seeds and
# regressions in fuzz/seeds and fuzz/regressions. Needs target/release/balancebot
# (`cargo build --release -p balancebot`). BENCHMARKS.md, "Fuzzing", has the campaign commands.
set -euo pipefail
cd "$(dirname "$0")/.."
corpus=fuzz/corpus
hw_corpus=nodes/hw_bridge/fuzz/corpus
bin=target/release/balancebot
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

for target in mcap_read bag_recover cdr_decode msgdef_parse params_load setup_load input_csv; do
    mkdir -p "$corpus/$target"
    for kind in seeds regressions; do
        if [ -d "fuzz/$kind/$target" ]; then
            cp fuzz/"$kind"/"$target"/* "$corpus/$target/"
        fi
    done
done

# bags our CLI writes: 0.2 s of each controller on both plants
for controller in pd lqr smc flc; do
    for plant in nonlinear paper-linear; do
        "$bin" sim --controller "$controller" --plant "$plant" -p balancebot.duration_s:=0.2 \
            --bag "$scratch/bags/$controller-$plant" > /dev/null
    done
done
# the fixtures, our bags and rosbag2's, plus CDR messages and schema texts taken out of them
FUZZ_CORPUS="$PWD/$corpus" FUZZ_EXTRA_BAGS="$scratch/bags" \
    cargo test --release -p rosbag --test fuzz -- --ignored --exact write_seed_corpus --quiet

# parameter files: every built-in one, as a file of its own and with overrides after a NUL
for file in config/robot.yaml config/presets/*.yaml config/scenarios/*.yaml; do
    name=$(echo "$file" | tr / _)
    cp "$file" "$corpus/params_load/$name"
    cp "$file" "$corpus/setup_load/$name"
    { cat "$file"; printf '\0controller.lqr.r:=2.0\nplant_sim.initial_state.tilt_rad:=0.1\n'; } \
        > "$corpus/setup_load/$name-overrides"
done

# sim --input-csv tables: the trajectory CSV sim writes (t and voltage among its columns)
"$bin" sim --controller lqr -p balancebot.duration_s:=0.05 --output-csv "$scratch/lqr.csv" > /dev/null
cp "$scratch/lqr.csv" "$corpus/input_csv/lqr-trajectory.csv"
printf 't,voltage\n0,0\n0.01,1.5\n0.02,-1.5\n0.03,0\n' > "$corpus/input_csv/step.csv"

# the serial frame decoder: every message type framed by the encoder (the unit tests' golden
# frames), written by the hw_bridge harness test
mkdir -p "$hw_corpus/frame_decoder" "$hw_corpus/frame_payload"
for kind in seeds regressions; do
    for target in frame_decoder frame_payload; do
        if [ -d "nodes/hw_bridge/fuzz/$kind/$target" ]; then
            cp nodes/hw_bridge/fuzz/"$kind"/"$target"/* "$hw_corpus/$target/"
        fi
    done
done
FUZZ_CORPUS="$PWD/$hw_corpus" \
    cargo test --release -p hw_bridge --test fuzz -- --ignored --exact write_seed_corpus --quiet

for dir in "$corpus"/* "$hw_corpus"/*; do
    printf '%-40s %5d files %8d bytes\n' "$dir" "$(ls "$dir" | wc -l)" "$(cat "$dir"/* | wc -c)"
done
