#!/usr/bin/python3
"""Episode affinity behind HAProxy from a foreign (Python grpcio) client.

Starts two $RUBID replicas (in-memory stores: episodes live in a replica's
memory, the store is not involved) and Debian's haproxy with the shipped
deploy/haproxy/haproxy.cfg on 127.0.0.1, then drives unary episodes through
the balancer the way docs/deployment.md tells a Python robot to:
  - StartEpisode answers with the `rubi-episode-id` header (initial metadata);
  - Observe and EndEpisode carrying it as request metadata reach the replica
    that holds the episode, every time;
  - without it, round-robin sends about half the calls to the other replica,
    which answers NOT_FOUND "... was lost with its replica ..." - why the
    header is needed.
Skips (exit 0 with a message) when haproxy is not installed.

Run: RUBID=build/server/rubid RUBI_PROTO_DIR=proto /usr/bin/python3 tests/python/test_balancer.py
"""
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_python_client as base  # noqa: E402  (model writer, stub generation, rubid start)

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIG = os.path.join(REPO, "deploy", "haproxy", "haproxy.cfg")
HAPROXY = shutil.which("haproxy") or "/usr/sbin/haproxy"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_accepting(port, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return True
        except OSError:
            time.sleep(0.05)
    return False


@unittest.skipUnless(os.path.exists(HAPROXY), "haproxy not installed (scripts/setup.sh)")
class BalancerAffinityTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        for var in ("RUBID", "RUBI_PROTO_DIR"):
            if not os.environ.get(var):
                raise RuntimeError("set %s (ctest does)" % var)
        cls.tmp = tempfile.mkdtemp(prefix="rubi_py_lb_")
        base.generate_stubs(os.environ["RUBI_PROTO_DIR"], cls.tmp)
        global grpc, pb, pb_grpc
        import grpc
        from rubi.v1 import active_recognition_pb2 as pb
        from rubi.v1 import active_recognition_pb2_grpc as pb_grpc

        model_dir = os.path.join(cls.tmp, "pytoys")
        base.write_model(model_dir)
        cls.replicas = []
        ports = []
        for i in range(2):
            d = os.path.join(cls.tmp, "r%d" % i)
            os.makedirs(d)
            proc, log, port = base.start_rubid(d, model_dir)
            cls.replicas.append((proc, log))
            ports.append(port)
        lb_port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("RUBI_")}
        env.update({"RUBI_LB_LISTEN": "127.0.0.1:%d" % lb_port,
                    "RUBI_REPLICA_1": "127.0.0.1:%d" % ports[0],
                    "RUBI_REPLICA_2": "127.0.0.1:%d" % ports[1],
                    "RUBI_LB_STATS_LISTEN": ""})
        cls.lb_log = open(os.path.join(cls.tmp, "haproxy.log"), "w+")
        cls.lb = subprocess.Popen([HAPROXY, "-db", "-f", CONFIG], env=env,
                                  stdout=cls.lb_log, stderr=subprocess.STDOUT)
        if not wait_accepting(lb_port, 10):
            raise RuntimeError("haproxy did not listen: " + base.read_log(cls.lb_log))
        cls.channel = grpc.insecure_channel("127.0.0.1:%d" % lb_port)
        cls.stub = pb_grpc.ActiveRecognitionStub(cls.channel)
        # Both replicas pass HAProxy's gRPC health check (inter 2s, rise 2)
        # before round-robin uses them: wait until StartEpisode reached both.
        deadline = time.time() + 20
        seen = set()
        while time.time() < deadline and len(seen) < 2:
            start = cls.stub.StartEpisode(pb.StartEpisodeRequest(
                arm=pb.ARM_RIGHT, model="pytoys", max_steps=4), timeout=5)
            seen.add(start.episode_id[3:11])  # the instance of the replica that made it
            time.sleep(0.1)
        if len(seen) < 2:
            raise RuntimeError("the balancer never used both replicas: " +
                               base.read_log(cls.lb_log))

    @classmethod
    def tearDownClass(cls):
        if getattr(cls, "channel", None):
            cls.channel.close()
        procs = [p for p, _ in getattr(cls, "replicas", [])]
        if getattr(cls, "lb", None):
            procs.append(cls.lb)
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def start(self):
        start, call = self.stub.StartEpisode.with_call(pb.StartEpisodeRequest(
            arm=pb.ARM_RIGHT, model="pytoys", policy="infogain", max_steps=3, seed=5,
            initial_wrist_angle=1.0), timeout=5)
        headers = dict(call.initial_metadata())
        self.assertEqual(headers.get("rubi-episode-id"), start.episode_id)
        return start

    def observe(self, start, with_header):
        metadata = (("rubi-episode-id", start.episode_id),) if with_header else ()
        angle = start.first_action.target_angle
        for step in range(1, 4):
            resp = self.stub.Observe(pb.ObserveRequest(
                episode_id=start.episode_id, wrist_angle=angle, step=step,
                belief=pb.BeliefObservation(probabilities=[0.1, 0.2, 0.7])),
                metadata=metadata, timeout=5)
            if resp.done:
                break
            angle = resp.next_action.target_angle
        self.stub.EndEpisode(pb.EndEpisodeRequest(episode_id=start.episode_id),
                             metadata=metadata, timeout=5)

    def test_header_keeps_every_episode_on_its_replica(self):
        for _ in range(20):
            self.observe(self.start(), with_header=True)

    def test_without_the_header_calls_reach_the_other_replica(self):
        lost = 0
        for _ in range(20):
            try:
                self.observe(self.start(), with_header=False)
            except grpc.RpcError as e:
                self.assertEqual(e.code(), grpc.StatusCode.NOT_FOUND, e.details())
                self.assertIn("was lost with its replica", e.details())
                lost += 1
        # Each episode needs 4 calls on the right replica out of 2: with
        # round-robin nearly all fail; never none.
        self.assertGreater(lost, 0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
