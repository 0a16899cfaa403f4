#!/usr/bin/python3
"""An active-object-recognition episode: turn the wrist where rubid says until it is sure.

    python3 aor_episode.py --target 127.0.0.1:50051 --model sim-toys --arm right

The robot's own per-view classifier would give the belief; here a made-up
one favours the last label so the example runs anywhere. With a model that
accepts images (GetModelInfo's accepts_images) pass image=jpeg_bytes to
observe() instead.
"""
import argparse

import rubi_client


def classify_view(num_labels, angle):
    """Stand-in for the robot's classifier: a belief over the model's labels."""
    belief = [1.0] * num_labels
    belief[-1] += 1.0 + abs(angle)
    return belief


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--target", default="127.0.0.1:50051")
    ap.add_argument("--token-file")
    ap.add_argument("--model", help="object model (default: the first rubid serves)")
    ap.add_argument("--arm", default="right", choices=["left", "right"])
    ap.add_argument("--policy", default="",
                    help="random, sequential, infogain, ... (default: the model's)")
    ap.add_argument("--max-steps", type=int, default=6)
    ap.add_argument("--confidence-stop", type=float, default=0.95)
    args = ap.parse_args()

    token = open(args.token_file).read().strip() if args.token_file else None
    with rubi_client.Client(args.target, token=token) as rubi:
        model = args.model or rubi.models()[0]["name"]
        angle = 0.0
        with rubi.episode(model, arm=args.arm, policy=args.policy, max_steps=args.max_steps,
                          confidence_stop=args.confidence_stop,
                          initial_wrist_angle=angle) as ep:
            if ep.first_action:
                angle = ep.first_action.target_angle
            while not ep.done:
                obs = ep.observe(angle, belief=classify_view(ep.num_labels, angle))
                print("step %d at %.2f rad: %s (%.2f)" % (obs.step, angle, obs.predicted_label,
                                                        obs.confidence))
                if obs.next_action:
                    angle = obs.next_action.target_angle  # turn the wrist here
        s = ep.summary
        print("%s after %d views (%s), %.2f s" % (s.final_label, s.steps, s.done_reason,
                                                s.duration_seconds))


if __name__ == "__main__":
    main()
