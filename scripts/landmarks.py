"""scripts/landmarks.py SEQ.json OUT.json SIGMA_VISIBLE SIGMA_HIDDEN SEED

Turns a projected real-hand sequence into MediaPipe HandLandmarker frames
with a stated noise model: every landmark present; visible ones off by
N(0, s_vis * palm) per axis, hidden ones by N(0, s_hid * palm), where palm is
the wrist-to-middle-MCP length in pixels."""
import json
import random
import sys

src, dst, s_vis, s_hid, seed = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
rng = random.Random(seed)
seq = json.load(open(src))
cam = seq["camera"]
names = ["wrist"] + [f"{f}_{j}" for f, js in [("thumb", ["cmc", "mcp", "ip", "tip"])] for j in js] + \
    [f"{f}_{j}" for f in ["index", "middle", "ring", "little"] for j in ["mcp", "pip", "dip", "tip"]]
def proj(p):
    return cam["fx"] * p[0] / p[2] + cam["cx"], cam["fy"] * p[1] / p[2] + cam["cy"]
label = {"left": "Right", "right": "Left"}[seq["hand"]["handedness"]]  # MediaPipe's, unmirrored view
for f in seq["frames"]:
    joints = f["truth"]["joints"]
    uv = [proj(p) for p in joints]
    palm = ((uv[0][0] - uv[9][0]) ** 2 + (uv[0][1] - uv[9][1]) ** 2) ** 0.5
    visible = set(f["truth"].get("visible", names))
    lms = []
    for j, (u, v) in enumerate(uv):
        s = (s_vis if names[j] in visible else s_hid) * palm
        u += rng.gauss(0, s); v += rng.gauss(0, s)
        z = (joints[j][2] - joints[0][2]) * cam["fx"] / (joints[0][2] * cam["width"])
        lms.append({"x": u / cam["width"], "y": v / cam["height"], "z": z, "visibility": 0.0})
    del f["markers"]
    f["mediapipe"] = {"landmarks": [lms], "worldLandmarks": [],
                      "handedness": [[{"categoryName": label, "score": 0.95, "index": 0, "displayName": label}]]}
json.dump(seq, open(dst, "w"))
