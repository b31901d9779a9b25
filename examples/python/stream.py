#!/usr/bin/env python3
"""Stream frames through a glovetrack session and print what comes back.

    glovetrack serve &
    python3 stream.py                            # 30 frames of the service's demo
    python3 stream.py recording.json --frames 100 --layout webxr
    python3 stream.py --url http://127.0.0.1:8080 --token "$TOKEN"

Creates a session for the sequence's camera, hand and glove, streams its
frames over the session's WebSocket one at a time and prints each
descriptor's status and wrist position, then deletes the session.
Needs `requests` and `websockets` (pip install requests websockets).
"""

import argparse
import base64
import json
import pathlib
import sys

import requests
from websockets.sync.client import connect

# What a frame may carry besides its time (`truth` is for evaluation only).
FRAME_KEYS = ("markers", "mediapipe", "image_base64")
SETTING_KEYS = ("camera", "hand", "glove", "mediapipe_mirrored")


def fail(what, response):
    """Exits with the service's problem `detail` (or the status line)."""
    try:
        detail = response.json().get("detail")
    except ValueError:
        detail = None
    sys.exit(f"{what}: {response.status_code} {detail or response.reason}")


def wrist(descriptor):
    """The wrist's position in the descriptor's layout."""
    layout = descriptor.get("layout", "native")
    if layout in ("webxr", "openxr"):
        return next(j["position"] for j in descriptor["joints"] if j["name"] == "wrist")
    if layout == "mediapipe":
        p = descriptor["landmarks"][0]
        return [p["x"], p["y"], p["z"]]
    return descriptor["joints"][0]


def frames_of(sequence, folder):
    """The sequence's frames as stream messages (image files inlined as base64)."""
    for frame in sequence["frames"]:
        message = {"t": frame["t"]}
        message.update({k: frame[k] for k in FRAME_KEYS if k in frame})
        if "image" in frame:
            message["image_base64"] = base64.b64encode((folder / frame["image"]).read_bytes()).decode()
        yield message


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sequence", nargs="?", help="a sequence file (default: the service's demo sequence)")
    parser.add_argument("--url", default="http://127.0.0.1:8080", help="the service (default: %(default)s)")
    parser.add_argument("--token", help="a bearer token of the service's --token-file")
    parser.add_argument("--layout", choices=["native", "webxr", "openxr", "mediapipe"], default="native")
    parser.add_argument("--frames", type=int, default=30, help="frames to stream (default: %(default)s)")
    args = parser.parse_args()

    base = args.url.rstrip("/")
    http = requests.Session()
    headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
    http.headers.update(headers)

    if args.sequence:
        path = pathlib.Path(args.sequence)
        sequence, folder = json.loads(path.read_text()), path.parent
    else:
        r = http.get(f"{base}/v1/demo/sequence", timeout=30)
        if not r.ok:
            fail("demo sequence", r)
        sequence, folder = r.json(), pathlib.Path(".")

    r = http.post(f"{base}/v1/sessions", json={k: sequence[k] for k in SETTING_KEYS if k in sequence}, timeout=10)
    if not r.ok:
        fail("create session", r)
    session = r.json()["id"]
    print(f"session {session}")

    stream = base.replace("http", "ws", 1) + f"/v1/sessions/{session}/stream?layout={args.layout}"
    errors = 0
    try:
        # Outside a browser the token goes in a header on the upgrade.
        with connect(stream, additional_headers=headers, open_timeout=10) as ws:
            hello = json.loads(ws.recv(timeout=10))
            print(f"stream open: {hello['layout']} layout, {hello['frames']} frames tracked before")
            for n, frame in enumerate(frames_of(sequence, folder)):
                if n == args.frames:
                    break
                ws.send(json.dumps(frame))
                # One answer per frame, in order: a descriptor or an error.
                message = json.loads(ws.recv(timeout=30))
                if message["type"] == "error":
                    errors += 1
                    print(f"frame {n}: {message['status']} {message['detail']}")
                    continue
                x, y, z = wrist(message)
                print(f"frame {message['frame']:4d}  t {message['t']:7.3f}  {message['status']:<9}  "
                      f"wrist {x:+.4f} {y:+.4f} {z:+.4f}")
    finally:
        http.delete(f"{base}/v1/sessions/{session}", timeout=10)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
