#!/usr/bin/env bash
# The simple glove against the unique glove on the same synthetic frames:
# exact markers with occlusion, another person's proportions (reference
# joints), labels removed to the finger and no DIP markers; also rendered
# images of the simple glove. Prints MPJPE per set and the CPU time of
# `glovetrack track` per frame for both gloves.
# Usage: scripts/simple-glove.sh [SEED...]   (default seeds 921-924; tune on others)
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="$*" DEFAULT_SEEDS="921 922 923 924"
# shellcheck source=measure.sh
. scripts/measure.sh
for s in "${seeds[@]}"; do
  for glove in unique simple; do
    $G synth --frames 300 --seed "$s" --occlusion --proportion-jitter 0.05 --glove $glove -o "$dir/$glove-$s.json"
    $G synth --frames 300 --seed "$s" --occlusion --proportion-jitter 0.05 --glove $glove --hand left --camera hd720 -o "$dir/$glove-left-hd720-$s.json"
    $G synth --frames 60 --seed "$s" --proportion-jitter 0.05 --glove $glove --images "$dir/img-$glove-$s" -o "$dir/images-$glove-$s.json"
  done
  $G synth --frames 300 --seed "$s" --occlusion --proportion-jitter 0.05 --glove simple --markers mcp,pip,dip,tip -o "$dir/simple-dip-$s.json"
done
for case in unique simple unique-left-hd720 simple-left-hd720 simple-dip images-unique images-simple; do
  echo "$case: $($G eval "$dir/$case"-[0-9]*.json | tail -n 1)"
done
# CPU per frame of `track` (process start and parsing included), marker sets
# only; each file three times, children's user + system time.
python3 - "$G" "$dir" <<'PY'
import glob, json, resource, subprocess, sys
g, d = sys.argv[1], sys.argv[2]
def cpu(pattern):
    files = sorted(glob.glob(f"{d}/{pattern}"))
    frames = sum(len(json.load(open(f))["frames"]) for f in files)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    for _ in range(3):
        for f in files:
            subprocess.run([g, "track", f], stdout=subprocess.DEVNULL, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    used = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return 1e6 * used / (3 * frames)
u = cpu("unique-*.json")
s = cpu("simple-[!d]*.json")  # not the DIP-marker set
print(f"track CPU per frame: unique {u:.0f} us, simple {s:.0f} us, ratio {s / u:.2f}")
PY
