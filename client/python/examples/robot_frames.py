#!/usr/bin/python3
"""A robot's camera loop: frames from a folder (or a webcam, with OpenCV) to rubid.

    python3 robot_frames.py --target 127.0.0.1:50051 --classroom room1 --robot rubi-1 \
        --folder ../../../var/models/face-api-demo --fps 2 --activity "Bus Song"
    python3 robot_frames.py --webcam 0 ...      # needs OpenCV (python3-opencv)

Streams the frames through one StreamFrames call with a bounded queue: with
--policy drop_oldest (a live camera) a slow rubid costs frames, never memory;
with block (the default) the loop waits and every frame is analysed. Prints
who rubid saw in each frame.
"""
import argparse
import contextlib
import itertools
import os
import sys
import time

import rubi_client


def folder_frames(folder, loop):
    files = sorted(os.path.join(folder, n) for n in os.listdir(folder)
                   if n.lower().endswith((".jpg", ".jpeg", ".png")))
    if not files:
        sys.exit("no photos in %s" % folder)
    for path in itertools.cycle(files) if loop else files:
        with open(path, "rb") as f:
            yield f.read()  # encoded JPEG/PNG bytes: no OpenCV needed


def webcam_frames(index):
    import cv2  # optional: only for --webcam
    cam = cv2.VideoCapture(index)
    if not cam.isOpened():
        sys.exit("cannot open webcam %d" % index)
    try:
        while True:
            ok, frame = cam.read()
            if not ok:
                return
            yield frame  # a BGR numpy array: sent as JPEG
    finally:
        cam.release()


def show(results, names):
    for r in results:
        if not r.ok:
            print("frame %d: %s" % (r.sequence, r.error))
            continue
        who = [names.get(f.person_id, f.person_id) if f.known else "unknown" for f in r.faces]
        joy = [round(f.expressions["joy"], 2) for f in r.faces]
        print("frame %d: %d faces %s joy %s (%.0f ms, %d dropped by rubid)"
              % (r.sequence, len(r.faces), who, joy, r.total_ms, r.dropped_before))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--target", default="127.0.0.1:50051")
    ap.add_argument("--token-file", help="file holding the robot credential's token")
    ap.add_argument("--tls-ca", help="CA certificate (PEM) of rubid's TLS certificate")
    ap.add_argument("--classroom", required=True)
    ap.add_argument("--robot", required=True)
    ap.add_argument("--camera", default="head")
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--folder", help="send the photos of this folder")
    src.add_argument("--webcam", type=int, help="send this OpenCV camera's frames")
    ap.add_argument("--loop", action="store_true", help="repeat the folder until Ctrl-C")
    ap.add_argument("--fps", type=float, default=5.0,
                    help="frames per second (0: as fast as possible)")
    ap.add_argument("--policy", default="block", choices=["block", "drop_oldest", "drop_newest"])
    ap.add_argument("--activity", help="run the frames inside this activity (a song)")
    args = ap.parse_args()

    token = open(args.token_file).read().strip() if args.token_file else None
    frames = folder_frames(args.folder, args.loop) if args.folder else webcam_frames(args.webcam)
    with rubi_client.Client(args.target, token=token, tls_ca=args.tls_ca) as rubi, \
            contextlib.ExitStack() as stack:
        try:  # names need a teacher's token; a robot's sees person ids
            names = {p.person_id: p.name for p in rubi.people(args.classroom)}
        except rubi_client.PermissionDeniedError:
            names = {}
        # StartActivity now, EndActivity when the loop ends (also on Ctrl-C).
        activity_id = (stack.enter_context(rubi.activity(args.classroom, args.robot, args.activity))
                       if args.activity else "")
        try:
            with rubi.frames(args.classroom, args.robot, args.camera, activity_id=activity_id,
                             policy=args.policy) as cam:
                for frame in frames:
                    t = time.monotonic()
                    if cam.send(frame) is None:
                        print("dropped a frame (rubid is behind)")
                    show(cam.poll(), names)
                    if args.fps > 0:
                        time.sleep(max(0.0, 1.0 / args.fps - (time.monotonic() - t)))
        except KeyboardInterrupt:
            return
        show(cam.results(), names)
        print("sent %d, dropped here %d, dropped by rubid %d"
              % (cam.sent, cam.dropped, cam.server_dropped))


if __name__ == "__main__":
    main()
