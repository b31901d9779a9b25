#!/usr/bin/env python3
"""Turns the real-world test set of hand-graph-cnn (pose_gt.mat, params.mat)
into a glovetrack joint recording: {camera, handedness, fps, frames}, metres.

    real-hands.py DATA_DIR RECORDING.json

DATA_DIR holds pose_gt.mat and params.mat (data/real_world_testset/ of that
repository). The data may not be redistributed; keep the output local.
Needs numpy and scipy.
"""
import json
import sys

import numpy as np
import scipy.io


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__.strip())
    data, out = sys.argv[1], sys.argv[2]
    pose = scipy.io.loadmat(f"{data}/pose_gt.mat")["pose_gt"].astype(np.float64)
    cam = scipy.io.loadmat(f"{data}/params.mat")["cam_param"][0].astype(np.float64)
    if pose.ndim != 3 or pose.shape[1:] != (21, 3):
        sys.exit(f"pose_gt has shape {pose.shape}, expected (N, 21, 3)")
    fx, fy, cx, cy = (float(v) for v in cam)
    recording = {
        "camera": {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": 1280, "height": 720},
        # The set is one left hand, camera frame with y down, in centimetres.
        "handedness": "left",
        "fps": 30.0,
        "frames": (pose / 100.0).round(6).tolist(),
    }
    with open(out, "w") as f:
        json.dump(recording, f)


if __name__ == "__main__":
    main()
