#!/usr/bin/env bash
# Accuracy on real captured hands: the real-world test set of the public
# repository 3d-hand-shape/hand-graph-cnn (data/real_world_testset/, one
# person's left hand, 583 frames of annotated 3D joints). The data may not
# be redistributed: pass the folder of a local copy holding pose_gt.mat and
# params.mat. Needs python3 with numpy and scipy.
# Usage: scripts/real-hands.sh DATA_DIR
set -euo pipefail
data=${1:?usage: scripts/real-hands.sh DATA_DIR (holding pose_gt.mat and params.mat)}
cd "$(dirname "$0")/.."
cargo build --release --quiet
G=target/release/glovetrack
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
python3 scripts/real-hands.py "$data" "$dir/recording.json"
frames=$(python3 -c 'import json,sys; print(len(json.load(open(sys.argv[1]))["frames"]))' "$dir/recording.json")
report() {
  python3 -c '
import json, sys
r = json.load(sys.stdin)
keys = ["mpjpe_mm", "mpjpe_wrist_relative_mm", "mpjpe_p95_mm", "uncertain_share",
        "mpjpe_tracking_mm", "confidence_error_rank_correlation", "iterations_per_frame"]
print("  ".join(f"{k} {r[k]:.3g}" for k in keys))'
}
# One frame at a time, the hand given as that very frame's joints: what
# the model can represent (every 25th frame).
singles=()
for ((i = 0; i < frames; i += 25)); do
  $G project-joints "$dir/recording.json" --all-visible --reference-frame "$i" --first "$i" --count 1 -o "$dir/single-$i.json"
  singles+=("$dir/single-$i.json")
done
echo "one frame, its own joints as the hand: $($G eval --json "${singles[@]}" | report)"
# The recording, the hand given as the first frame's joints or its length.
for hand in reference length; do
  for seen in all-visible occluded; do
    flags=()
    [ "$seen" = all-visible ] && flags+=(--all-visible)
    [ "$hand" = length ] && flags+=(--length-only)
    $G project-joints "$dir/recording.json" ${flags[@]+"${flags[@]}"} -o "$dir/$hand-$seen.json"
    echo "$seen, hand as $hand, live (--causal): $($G eval --json --causal "$dir/$hand-$seen.json" | report)"
    echo "$seen, hand as $hand, steadied: $($G eval --json "$dir/$hand-$seen.json" | report)"
  done
done
