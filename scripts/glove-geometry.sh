#!/usr/bin/env bash
# How tracking through images holds up when the glove's real dimensions
# differ from the glove file the tracker is given (issue: glove geometry).
# For each dimension of gloves/unique.json (finger radii, the thumb's
# metacarpal radius, palm thickness, forearm radius, band width, the discs'
# radius, the caps' length, the wrist band's width), scaled by 0.75 and
# 1.25, and for discs standing proud of the palm (`disc_height`, flat in
# the file): render each seed with the changed glove (`synth --images
# --glove-file`), then track the frames twice, told the true dimensions and
# told the nominal glove. Prints MPJPE for both and their ratio, per
# variant, over all seeds.
# Usage: scripts/glove-geometry.sh [SEED...]   (default seeds 901-904;
# tune on others). FRAMES (default 300) sets each sequence's length,
# VARIANTS (default all) which variants to run, e.g. "disc_height=0.02",
# TRACK (default none) extra options for `eval`.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="$*" DEFAULT_SEEDS="901 902 903 904"
# shellcheck source=measure.sh
. scripts/measure.sh
frames=${FRAMES:-300}

mpjpe() { "$G" eval ${TRACK:-} --json "$@" | python3 -c 'import json, sys; print(round(json.load(sys.stdin)["mpjpe_mm"], 2))'; }

variants="nominal"
for key in finger_radius thumb_metacarpal_radius palm_half_thickness forearm_radius \
  band_width disc_radius cap_length wrist_band_width; do
  variants+=" $key*0.75 $key*1.25"
done
variants+=" disc_height=0.01 disc_height=0.02"
variants=${VARIANTS:-$variants}
printf '%-34s %10s %10s %7s\n' variant "true mm" "nominal mm" ratio
for variant in $variants; do
  true_files=()
  nominal_files=()
  for s in "${seeds[@]}"; do
    case="$dir/$s-${variant//[*.=]/_}"
    python3 - "$variant" gloves/unique.json "$case-glove.json" <<'PY'
import json, re, sys
variant, nominal, out = sys.argv[1:4]
glove = json.load(open(nominal))
bw = glove["band_width"]
sizes = {"disc_radius": 2 * bw, "cap_length": bw, "wrist_band_width": 2 * bw}
if variant != "nominal":
    key, op, value = re.fullmatch(r"(\w+)([*=])(.+)", variant).groups()
    value = float(value)
    holder = glove["surface"] if key in glove["surface"] or key == "disc_height" else glove
    old = holder.get(key, sizes.get(key, 0.0))
    scale = lambda v: v * value if op == "*" else value
    holder[key] = [scale(v) for v in old] if isinstance(old, list) else scale(old)
json.dump(glove, open(out, "w"))
PY
    "$G" synth --frames "$frames" --seed "$s" --images "$case-frames" \
      --glove-file "$case-glove.json" -o "$case-true.json"
    python3 -c 'import json, sys; s = json.load(open(sys.argv[1])); s["glove"] = "unique"; json.dump(s, open(sys.argv[2], "w"))' \
      "$case-true.json" "$case-nominal.json"
    true_files+=("$case-true.json")
    nominal_files+=("$case-nominal.json")
  done
  told_true=$(mpjpe "${true_files[@]}")
  told_nominal=$(mpjpe "${nominal_files[@]}")
  printf '%-34s %10s %10s %7s\n' "$variant" "$told_true" "$told_nominal" \
    "$(python3 -c "print(f'{$told_nominal / $told_true:.2f}')")"
done
