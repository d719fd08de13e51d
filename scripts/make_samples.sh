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
# A VLM planner (the loopback mock in scripts/mock_vlm.py, no key), so the answers carry
# per-frontier descriptions and reasoning.
port=18931
python3 scripts/mock_vlm.py "$port" > "$tmp/mock.log" 2>&1 &
mock=$!
trap 'kill $mock 2>/dev/null || true' EXIT
for _ in $(seq 50); do grep -q "ready on" "$tmp/mock.log" 2>/dev/null && break; sleep 0.1; done
VLLM_API_KEY=none "$gsnav" run --house 2 --target bed --size 96x72 --max-steps 60 --planner vlm --vlm-preset vllm --vlm-url "http://127.0.0.1:$port/v1" --vlm-model mock \
  --out "$tmp/c.png" --record "$out/house2_bed_vlm_mock.mcap" --overwrite
rm -rf "$tmp"
ls -l "$out"
