#!/usr/bin/env bash
# How tracking through images holds up when the glove's real dimensions
# differ from the glove file the tracker is given (issue: glove geometry).
# For each dimension of gloves/unique.json's surface (finger radii, the
# thumb's metacarpal radius, palm thickness, forearm radius, band width),
# scaled by 0.75 and 1.25: render each seed with the changed glove
# (`synth --images --glove-file`), then track the frames twice, told the
# true dimensions and told the nominal glove. Prints MPJPE for both and
# their ratio, per variant, over all seeds.
# Usage: scripts/glove-geometry.sh [SEED...]   (default seeds 901-904;
# tune on others). FRAMES (default 300) sets each sequence's length.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="$*" DEFAULT_SEEDS="901 902 903 904"
# shellcheck source=measure.sh
. scripts/measure.sh
frames=${FRAMES:-300}

mpjpe() { "$G" eval --json "$@" | python3 -c 'import json, sys; print(round(json.load(sys.stdin)["mpjpe_mm"], 2))'; }

variants="nominal"
for key in finger_radius thumb_metacarpal_radius palm_half_thickness forearm_radius band_width; do
  variants+=" $key*0.75 $key*1.25"
done
printf '%-34s %10s %10s %7s\n' variant "true mm" "nominal mm" ratio
for variant in $variants; do
  true_files=()
  nominal_files=()
  for s in "${seeds[@]}"; do
    case="$dir/$s-${variant//[*.]/_}"
    python3 - "$variant" gloves/unique.json "$case-glove.json" <<'PY'
import json, sys
variant, nominal, out = sys.argv[1:4]
glove = json.load(open(nominal))
if variant != "nominal":
    key, factor = variant.split("*")
    factor = float(factor)
    if key == "band_width":
        glove[key] *= factor
    else:
        value = glove["surface"][key]
        glove["surface"][key] = [v * factor for v in value] if isinstance(value, list) else value * factor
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
