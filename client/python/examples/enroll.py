#!/usr/bin/python3
"""Enrols the children of a classroom from folders of photos, one sub-folder per child.

    photos/Ada/1.jpg photos/Ada/2.jpg photos/Ben/1.jpg ...
    python3 enroll.py --target 127.0.0.1:50051 --classroom room1 photos/
    python3 enroll.py --classroom room1 --name Ada photos/Ada     # one person

Each photo must show exactly one face (--crops: photos are tight face crops).
Names already enrolled are skipped. Needs a teacher's (or admin's) token
when rubid has credentials.
"""
import argparse
import sys

import rubi_client


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder")
    ap.add_argument("--target", default="127.0.0.1:50051")
    ap.add_argument("--token-file")
    ap.add_argument("--classroom", required=True)
    ap.add_argument("--name", help="enrol the folder's photos as this one person")
    ap.add_argument("--role", default="toddler", choices=["toddler", "adult", "teacher"])
    ap.add_argument("--crops", action="store_true", help="the photos are tight face crops")
    args = ap.parse_args()

    token = open(args.token_file).read().strip() if args.token_file else None
    with rubi_client.Client(args.target, token=token) as rubi:
        try:
            if args.name:
                people = {args.name: rubi.enroll_folder(args.classroom, args.name, args.folder,
                                                        role=args.role, face_crops=args.crops)}
            else:
                people = rubi.enroll_folders(args.classroom, args.folder, role=args.role,
                                             face_crops=args.crops)
        except rubi_client.RubiError as e:
            sys.exit("enrolment failed: %s" % e)
        for name, person in people.items():
            print("enrolled %s as %s from %d photos" % (name, person.person_id, person.num_images))
        print("%s now has %d people" % (args.classroom, len(rubi.people(args.classroom))))


if __name__ == "__main__":
    main()
