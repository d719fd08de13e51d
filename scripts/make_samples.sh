#!/usr/bin/env bash
# Regenerates the sample recordings in recordings/samples/ (small files made by gsnav itself; a
# test opens them with the current reader, so a change of the event schema means running this).
#   scripts/make_samples.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gsnav/target}"
cargo build --release -p gsnav --locked
gsnav="$CARGO_TARGET_DIR/release/gsnav"
out=recordings/samples
tmp=$(mktemp -d)
# A success: house 1's chair with the prior planner and the perfect detector.
"$gsnav" run --house 1 --target chair --size 96x72 --max-steps 120 --out "$tmp/a.png" --record "$out/house1_chair_success.mcap" --overwrite
# A failure with re-verification at work: the noisy detector's false positives are rejected.
"$gsnav" run --house 4 --target toilet --size 96x72 --max-steps 60 --detector-errors noisy --out "$tmp/b.png" --record "$out/house4_toilet_noisy.mcap" --overwrite
rm -rf "$tmp"
ls -l "$out"
