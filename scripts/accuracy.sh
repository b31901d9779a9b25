#!/usr/bin/env bash
# Accuracy on synthetic sequences shaped like the held-out sets of the core
# issue: another person's proportions (reference joints), VGA and 720p
# cameras, right and left hands, occlusion; 2 px noise with spurious
# candidates and fast motion; a hand known only by its length. Each case is
# scored causally (`track --causal`, as live sessions run), as `track` runs
# by default (depth steadied over the recording) and with `track --smooth`.
# Usage: scripts/accuracy.sh [SEED...]   (default seeds 901-904; tune on others)
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="$*" DEFAULT_SEEDS="901 902 903 904"
# shellcheck source=measure.sh
. scripts/measure.sh
for s in "${seeds[@]}"; do
  $G synth --frames 300 --seed "$s" --occlusion --proportion-jitter 0.05 -o "$dir/exact-right-vga-$s.json"
  $G synth --frames 300 --seed "$s" --occlusion --proportion-jitter 0.05 --hand left --camera hd720 -o "$dir/exact-left-hd720-$s.json"
  $G synth --frames 300 --seed "$s" --noise 2 --spurious 0.5 --motion fast --proportion-jitter 0.05 -o "$dir/noisy-fast-$s.json"
  $G synth --frames 300 --seed "$s" --noise 2 --spurious 0.5 --motion fast --proportion-jitter 0.05 --hand left --camera hd720 -o "$dir/noisy-fast-left-hd720-$s.json"
  $G synth --frames 300 --seed "$s" --noise 2 --spurious 0.5 --motion fast --occlusion --proportion-jitter 0.05 -o "$dir/occluded-noisy-fast-$s.json"
  # All 21 joints seen through a 1920x1080 camera (as captured joints projected).
  $G synth --frames 300 --seed "$s" --proportion-jitter 0.05 --camera hd1080 -o "$dir/joints-hd1080-$s.json"
  # The same hands described only by their length: the tracker starts from
  # default proportions and learns them.
  for from in exact-right-vga joints-hd1080; do
    python3 - "$dir/$from-$s.json" "$dir/$from-length-only-$s.json" <<'PY'
import json, math, sys
seq = json.load(open(sys.argv[1]))
j = seq["hand"]["reference_joints"]
length = math.dist(j[0], j[9]) + sum(math.dist(j[k], j[k + 1]) for k in (9, 10, 11))
seq["hand"] = {"handedness": seq["hand"].get("handedness", "right"), "hand_length": length}
json.dump(seq, open(sys.argv[2], "w"))
PY
  done
done
for case in exact-right-vga exact-left-hd720 noisy-fast noisy-fast-left-hd720 occluded-noisy-fast exact-right-vga-length-only joints-hd1080 joints-hd1080-length-only; do
  echo "$case, causal: $($G eval --causal "$dir/$case"-[0-9]*.json | tail -n 1)"
  echo "$case: $($G eval "$dir/$case"-[0-9]*.json | tail -n 1)"
  echo "$case, smoothed: $($G eval --smooth "$dir/$case"-[0-9]*.json | tail -n 1)"
done
