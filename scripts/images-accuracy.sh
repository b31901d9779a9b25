#!/usr/bin/env bash
# Tracking through rendered glove frames against the same frames' exact
# markers. For each seed: `synth --images` renders a 640x480 sequence of the
# unique glove; the exact sequence gives, for the markers each image shows,
# their joints' true projections. Three scores per seed set:
#   images          - through the detector, markers on the glove's surface
#   joints          - the same detections, taken to lie on the joints
#   exact           - the visible joints' own projections
# Usage: scripts/images-accuracy.sh [SEED...]   (default seeds 901-904;
# tune on others). FRAMES (default 300) sets the length of each sequence,
# CAMERA (default vga; hd720, hd1080) the camera preset.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="$*" DEFAULT_SEEDS="901 902 903 904"
# shellcheck source=measure.sh
. scripts/measure.sh
frames=${FRAMES:-300}
camera=${CAMERA:-vga}
for s in "${seeds[@]}"; do
  $G synth --frames "$frames" --seed "$s" --camera "$camera" --images "$dir/frames-$s" -o "$dir/images-$s.json"
  python3 - "$dir/images-$s.json" "$dir/exact-$s.json" "$dir/joints-$s.json" gloves/unique.json <<'PY'
import json, sys
images, exact, joints, glove = sys.argv[1:5]
NAMES = ["wrist"] + [f"{f}_{j}" for f, js in [
    ("thumb", ["cmc", "mcp", "ip", "tip"])] + [(f, ["mcp", "pip", "dip", "tip"])
    for f in ["index", "middle", "ring", "little"]] for j in js]
seq = json.load(open(images))
cam = seq["camera"]
frames = []
for f in seq["frames"]:
    truth = f["truth"]
    visible = set(truth.get("visible", []))
    markers = []
    for name, (x, y, z) in zip(NAMES, truth["joints"]):
        if name in visible:
            markers.append({"joint": name, "x": cam["fx"] * x / z + cam["cx"],
                            "y": cam["fy"] * y / z + cam["cy"]})
    frames.append({"t": f["t"], "markers": markers, "truth": truth})
json.dump({**seq, "frames": frames}, open(exact, "w"))
on_joints = json.load(open(glove))
on_joints["marker_placement"] = "joints"
json.dump({**seq, "glove": on_joints}, open(joints, "w"))
PY
done
for case in images joints exact; do
  echo "$case: $($G eval "$dir/$case"-*.json | tail -n 1)"
done
for case in images exact; do
  echo "$case, smoothed: $($G eval --smooth "$dir/$case"-*.json | tail -n 1)"
done
