#!/usr/bin/env bash
# What the detector finds of gloves drawn otherwise than it was tuned on:
# `detect --bench` renders 640x480 frames (noise up to 4/255) and scores
# recall (visible markers found with the right label), by marker kind, and
# wrong labels per frame, for each variant: blur, shading and light,
# colour cast, a sleeve over the wrist band (render settings), and the
# glove's band width, caps, discs (the glove file).
# Usage: scripts/detector-recall.sh [SEED]   (default seed 7; the detector's
# thresholds were set on the default bench seed 1). FRAMES (default 200).
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="${1:-}" DEFAULT_SEEDS="7"
# shellcheck source=measure.sh
. scripts/measure.sh
frames=${FRAMES:-200}

glove() { # KEY VALUE: the unique glove with one field set (surface fields too)
  python3 - "$1" "$2" gloves/unique.json <<'PY'
import json, sys
key, value, path = sys.argv[1], float(sys.argv[2]), sys.argv[3]
glove = json.load(open(path))
(glove["surface"] if key in glove["surface"] or key == "disc_height" else glove)[key] = value
print(json.dumps(glove))
PY
}

run() { # NAME BENCH-ARGS...
  local name=$1
  shift
  "$G" detect --bench --frames "$frames" --seed "${seeds[0]}" --repeat 1 "$@" 2>/dev/null |
    python3 -c '
import json, sys
r = json.load(sys.stdin)
k = r["score"]["by_kind"]
share = lambda v: f"{100 * v[1] / max(v[0], 1):5.1f}"
kinds = " ".join(share(k[kind]) for kind in ["disc", "ring", "cap", "wrist"])
recall, wrong = 100 * r["recall"], r["wrong_per_frame"]
print(f"{sys.argv[1]:<34} {recall:6.1f} {kinds} {wrong:7.3f}")' "$name"
}

render() { echo "$1" > "$dir/render.json"; echo "--render-config $dir/render.json"; }
with_glove() { glove "$1" "$2" > "$dir/glove-$1-$2.json"; echo "--glove $dir/glove-$1-$2.json"; }

printf '%-34s %6s %5s %5s %5s %5s %7s\n' variant "all %" disc ring cap wrist "wrong/f"
run "as tuned (blur up to 0.5 px)"
run "blur up to 1.5 px" --blur 1.5
run "blur up to 2.5 px" --blur 2.5
run "noise up to 10/255" --noise 10
# shellcheck disable=SC2046
{
  run "light from the side, hard shading" $(render '{"light": [1.0, -0.2, -0.3], "ambient": 0.2, "specular": 0.3}')
  run "dim (gain 0.55)" $(render '{"gain": 0.55}')
  run "colour cast (1.15, 1.0, 0.8)" $(render '{"colour_cast": [1.15, 1.0, 0.8]}')
  run "sleeve over half the wrist band" $(render '{"sleeve": 0.5}')
  run "sleeve over 80 % of it" $(render '{"sleeve": 0.8}')
  run "bands 3 mm wide" $(with_glove band_width 0.003)
  run "bands 5 mm wide" $(with_glove band_width 0.005)
  run "caps 2.5 mm long" $(with_glove cap_length 0.0025)
  run "caps 6 mm long" $(with_glove cap_length 0.006)
  run "discs 6 mm across" $(with_glove disc_radius 0.003)
  run "discs 12 mm across" $(with_glove disc_radius 0.006)
  run "discs 3.7 mm proud of the palm" $(with_glove disc_height 0.02)
  run "wrist band 5 mm wide" $(with_glove wrist_band_width 0.005)
}
