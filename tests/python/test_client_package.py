#!/usr/bin/python3
"""The Python client package (client/python, `rubi_client`) against a real rubid.

Installs the package the way a robot developer does (pip install
--no-deps --no-build-isolation --target <tmp> from a copy of client/python,
so the checkout is not written to) and imports it from there only. Checks
that the committed stubs match proto/ (generate_stubs.py --check) and that
importing needs nothing beyond grpcio and protobuf. Then starts $RUBID on
127.0.0.1:0 (--port-file, a toy object model written by
test_python_client.py's helpers, an in-memory store) and drives it only
through rubi_client:
  - an episode as a context manager (StartEpisode on enter, EndEpisode on
    exit, also when the block raised: rubid then says the episode "was
    ended"), the `rubi-episode-id` metadata taken from StartEpisode's header;
  - errors as RubiError subclasses with rubid's code and message, and a
    bearer token on every call (a second rubid with a credentials file);
  - behind HAProxy with two replicas (deploy/haproxy/haproxy.cfg): every
    episode stays on its replica (skipped without haproxy);
  - with the face-api weights and demo photos (var/models/face-api*,
    scripts/fetch-face-models.sh; skipped without them): enrolment from a
    folder, an activity, the frame stream's backpressure (a bounded queue:
    drop_newest drops and every accepted frame is answered; block answers
    every frame), a bad frame answered in-stream, and analytics as dicts.

Run: RUBID=build/server/rubid RUBI_PROTO_DIR=proto /usr/bin/python3 tests/python/test_client_package.py
"""
import hashlib
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import test_python_client as base  # noqa: E402  (model writer, rubid start)

REPO = os.path.dirname(os.path.dirname(HERE))
PACKAGE_SRC = os.path.join(REPO, "client", "python")
FACEAPI = os.path.join(REPO, "var", "models", "face-api")
DEMO_DIR = os.path.join(REPO, "var", "models", "face-api-demo")
HAVE_FACES = (os.path.exists(os.path.join(FACEAPI, "face_landmark_68_model-weights_manifest.json"))
              and all(os.path.exists(os.path.join(DEMO_DIR, "sample%d.jpg" % i))
                      for i in (1, 2)))
FACES_SKIP = "face-api weights or demo photos missing; run scripts/fetch-face-models.sh"
HAPROXY = shutil.which("haproxy") or "/usr/sbin/haproxy"
HAPROXY_CFG = os.path.join(REPO, "deploy", "haproxy", "haproxy.cfg")

TMP = None
SITE = None
rubi_client = None
grpc = None


def setUpModule():
    """pip-installs client/python into a temporary --target and imports it from there."""
    global TMP, SITE, rubi_client, grpc
    for var in ("RUBID", "RUBI_PROTO_DIR"):
        if not os.environ.get(var):
            raise RuntimeError("set %s (ctest does)" % var)
    TMP = tempfile.mkdtemp(prefix="rubi_py_pkg_")
    src = os.path.join(TMP, "src")
    shutil.copytree(PACKAGE_SRC, src, ignore=shutil.ignore_patterns(
        "build", "*.egg-info", "__pycache__", "dist"))
    SITE = os.path.join(TMP, "site")
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
           "--no-index", "--disable-pip-version-check", "--quiet", "--target", SITE, src]
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if proc.returncode != 0:
        raise RuntimeError("%s failed (%d):\n%s" % (" ".join(cmd), proc.returncode, proc.stdout))
    sys.path.insert(0, SITE)
    import grpc as grpc_module
    import rubi_client as module
    grpc, rubi_client = grpc_module, module
    if not os.path.abspath(rubi_client.__file__).startswith(SITE + os.sep):
        raise RuntimeError("imported rubi_client from %s, not the install" % rubi_client.__file__)


def tearDownModule():
    for log in LOGS:
        log.close()
    if TMP:
        shutil.rmtree(TMP, ignore_errors=True)


LOGS = []


def stop(proc, timeout=10):
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


EXAMPLES = os.path.join(PACKAGE_SRC, "examples")


def run_example(name, *args):
    """Runs client/python/examples/<name> with the installed package; returns its output."""
    env = dict(os.environ, PYTHONPATH=SITE)
    proc = subprocess.run([sys.executable, os.path.join(EXAMPLES, name)] + list(args), env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=120)
    if proc.returncode != 0:
        raise AssertionError("%s %s exited %d:\n%s" % (name, " ".join(args), proc.returncode,
                                                       proc.stdout))
    return proc.stdout


def run_rubid(name, extra_args=(), timeout=20):
    d = os.path.join(TMP, name)
    os.makedirs(d)
    model_dir = os.path.join(d, "pytoys")
    base.write_model(model_dir)
    proc, log, port = base.start_rubid(d, model_dir, list(extra_args), timeout=timeout)
    LOGS.append(log)
    return proc, log, port


class PackageTest(unittest.TestCase):
    """The install itself: files, metadata, stubs, imports."""

    def test_installed_files_and_metadata(self):
        pkg = os.path.join(SITE, "rubi_client")
        for name in ("__init__.py", "client.py", "frames.py", "errors.py", "types.py",
                     "py.typed", os.path.join("v1", "perception_pb2.py"),
                     os.path.join("v1", "active_recognition_pb2_grpc.py")):
            self.assertTrue(os.path.exists(os.path.join(pkg, name)), name)
        dist = [n for n in os.listdir(SITE) if n.startswith("rubi_client-")
                and n.endswith(".dist-info")]
        self.assertEqual(len(dist), 1, os.listdir(SITE))
        with open(os.path.join(SITE, dist[0], "METADATA")) as f:
            requires = sorted(re.match(r"Requires-Dist: *([A-Za-z0-9_.-]+)", line).group(1)
                              for line in f if line.startswith("Requires-Dist:")
                              and "extra ==" not in line)
        self.assertEqual(requires, ["grpcio", "protobuf"])

    def test_committed_stubs_match_proto(self):
        """Fails when proto/ changed and client/python/generate_stubs.py was not rerun."""
        proc = subprocess.run([sys.executable, os.path.join(PACKAGE_SRC, "generate_stubs.py"),
                               "--check", "--proto-dir", os.environ["RUBI_PROTO_DIR"]],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.assertEqual(proc.returncode, 0, proc.stdout)
        self.assertIn("stubs match", proc.stdout)

    def test_imports_only_grpc_and_protobuf(self):
        code = ("import sys; sys.path.insert(0, %r); import rubi_client\n"
                "rubi_client.to_image(b'\\xff\\xd8')\n"
                "import rubi_client.v1.admin_pb2_grpc\n"
                "names = {m.split('.')[0] for m in sys.modules}\n"
                "print(' '.join(sorted(n for n in names if n in ('numpy', 'cv2', 'grpc', "
                "'google', 'rubi'))))" % SITE)
        out = subprocess.run([sys.executable, "-I", "-c", code], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
        self.assertEqual(out.returncode, 0, out.stdout)
        # No numpy/cv2 import, and no top-level `rubi` package (the stubs live in rubi_client.v1).
        self.assertEqual(out.stdout.split(), ["google", "grpc"])


class EpisodeAndErrorTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.proc, cls.log, port = run_rubid("aor")
        cls.client = rubi_client.Client("127.0.0.1:%d" % port, timeout=5)
        # Raw calls (generated stubs of the install) to see what rubid holds.
        from rubi_client.v1 import active_recognition_pb2, active_recognition_pb2_grpc
        cls.pb = active_recognition_pb2
        cls.raw = active_recognition_pb2_grpc.ActiveRecognitionStub(cls.client.channel)

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        stop(cls.proc)

    def assert_ended(self, episode_id):
        with self.assertRaises(grpc.RpcError) as ctx:
            self.raw.EndEpisode(self.pb.EndEpisodeRequest(episode_id=episode_id), timeout=5)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.NOT_FOUND)
        self.assertIn("was ended at", ctx.exception.details())

    def test_models(self):
        models = self.client.models()
        self.assertEqual([m["name"] for m in models], ["pytoys"])
        self.assertEqual(models[0]["labels"], base.LABELS)
        self.assertEqual(models[0]["default_policy"], "infogain")

    def test_episode_context_manager(self):
        with self.client.episode("pytoys", arm="right", policy="infogain", max_steps=4, seed=3,
                                 initial_wrist_angle=1.0) as ep:
            self.assertRegex(ep.id, r"^ep_[0-9a-f]{32}$")
            # The affinity comes from StartEpisode's `rubi-episode-id` header.
            self.assertEqual(ep.affinity, ep.id)
            self.assertEqual(ep.num_labels, 3)
            self.assertIsInstance(ep.first_action, rubi_client.Action)
            self.assertAlmostEqual(ep.first_action.target_angle, 1.8, places=9)
            angle = ep.first_action.target_angle
            steps = []
            while not ep.done:
                obs = ep.observe(angle, belief=[0.1, 0.2, 0.7], include_posterior=True)
                self.assertIsInstance(obs, rubi_client.Observation)
                steps.append(obs.step)
                self.assertEqual(obs.predicted_label, "duck")
                self.assertEqual(obs.top[0].label, "duck")
                self.assertAlmostEqual(sum(obs.posterior), 1.0, places=5)
                if not obs.done:
                    angle = obs.next_action.target_angle
            self.assertEqual(steps, [1, 2, 3, 4])
            self.assertEqual(obs.done_reason, "budget")
            self.assertIsNone(obs.next_action)
            self.assertIsNone(ep.summary)
        self.assertTrue(ep.ended)
        self.assertIsInstance(ep.summary, rubi_client.EpisodeSummary)
        self.assertEqual(ep.summary.steps, 4)
        self.assertEqual(ep.summary.final_label, "duck")
        self.assertEqual(len(ep.summary.visited_angles), 4)
        self.assert_ended(ep.id)

    def test_episode_ends_when_the_block_raises(self):
        class RobotFault(Exception):
            pass

        with self.assertRaises(RobotFault):
            with self.client.episode("pytoys", arm="left", policy="random", seed=1) as ep:
                ep.observe(1.0, belief=[1, 1, 2])
                raise RobotFault("the gripper dropped the toy")
        self.assertTrue(ep.ended)
        self.assertEqual(ep.summary.steps, 1)
        self.assert_ended(ep.id)

        # A RubiError inside the block also ends the episode, and is the one raised.
        with self.assertRaises(rubi_client.InvalidArgumentError) as ctx:
            with self.client.episode("pytoys", arm="left") as ep2:
                ep2.observe(1.0, belief=[0.5, 0.5])
        self.assertEqual(ctx.exception.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("belief has 2 entries but model has 3 labels", ctx.exception.message)
        self.assertEqual(ctx.exception.method, "rubi.v1.ActiveRecognition/Observe")
        self.assert_ended(ep2.id)

    def test_errors_carry_code_and_message(self):
        with self.assertRaises(rubi_client.NotFoundError) as ctx:
            with self.client.episode("nope", arm="left"):
                self.fail("StartEpisode of an unknown model succeeded")
        e = ctx.exception
        self.assertIsInstance(e, rubi_client.RubiError)
        self.assertEqual(e.code, grpc.StatusCode.NOT_FOUND)
        self.assertIn("available models: pytoys", e.message)
        self.assertIn("NOT_FOUND", str(e))

        with self.assertRaises(rubi_client.InvalidArgumentError) as ctx:
            self.client.episode("pytoys", arm=0).start()
        self.assertIn("arm must be ARM_LEFT or ARM_RIGHT", ctx.exception.message)

        # Steps are checked: an observation another client slipped in is refused.
        with self.client.episode("pytoys", arm="right", max_steps=5) as ep:
            ep.observe(1.0, belief=[1, 1, 1])
            self.raw.Observe(self.pb.ObserveRequest(
                episode_id=ep.id, wrist_angle=1.0, step=2,
                belief=self.pb.BeliefObservation(probabilities=[1, 1, 1])), timeout=5)
            with self.assertRaises(rubi_client.AbortedError):
                ep.observe(1.0, belief=[1, 1, 1])

        # Analytics of a classroom rubid never heard of.
        with self.assertRaises(rubi_client.NotFoundError) as ctx:
            self.client.rubigram("no-such-room")
        self.assertIn("no-such-room", ctx.exception.message)

        with self.assertRaises(ValueError):
            self.client.episode("pytoys", arm="middle")

    def test_example_aor_episode(self):
        out = run_example("aor_episode.py", "--target", self.client.target, "--model", "pytoys",
                          "--policy", "infogain", "--max-steps", "3", "--confidence-stop", "0")
        self.assertIn("step 1 at", out)
        self.assertIn("duck after 3 views (budget)", out)

    def test_unreachable(self):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        with rubi_client.Client("127.0.0.1:%d" % port, timeout=2) as c:
            with self.assertRaises(rubi_client.UnavailableError):
                c.models()


class TokenTest(unittest.TestCase):
    TOKENS = {"robot-1": ("robot", "r0b0t-t0ken"), "teacher-1": ("teacher", "teach-t0ken")}

    @classmethod
    def setUpClass(cls):
        creds = os.path.join(TMP, "credentials.yaml")
        with open(creds, "w") as f:
            for name, (role, token) in cls.TOKENS.items():
                f.write("- {name: %s, role: %s, token_sha256: %s}\n" % (
                    name, role, hashlib.sha256(token.encode()).hexdigest()))
        cls.proc, cls.log, cls.port = run_rubid("auth", ["--credentials-file", creds,
                                                         "--faces", "false"])

    @classmethod
    def tearDownClass(cls):
        stop(cls.proc)

    def client(self, name=None):
        return rubi_client.Client("127.0.0.1:%d" % self.port, timeout=5,
                                  token=self.TOKENS[name][1] if name else None)

    def test_token_on_every_call(self):
        with self.client() as c:
            with self.assertRaises(rubi_client.UnauthenticatedError) as ctx:
                c.models()
            self.assertIn("missing 'authorization: Bearer <token>' metadata", ctx.exception.message)
        with self.client("robot-1") as c:
            with c.episode("pytoys", arm="right", max_steps=2) as ep:
                ep.observe(1.0, belief=[1, 2, 3])
            self.assertEqual(ep.summary.steps, 1)
        with self.client("teacher-1") as c:
            self.assertEqual(len(c.models()), 1)
            with self.assertRaises(rubi_client.PermissionDeniedError) as ctx:
                c.episode("pytoys", arm="right").start()
            self.assertIn("credential 'teacher-1' has role teacher", ctx.exception.message)

    def test_token_on_streams(self):
        with self.client() as c:
            with self.assertRaises(rubi_client.UnauthenticatedError):
                with c.frames("room", "rubi-1", "head") as cam:
                    cam.send(b"\xff\xd8\xff")
        # With the robot's token the stream passes the credentials check and
        # reaches the face services (off on this rubid: answered in-stream).
        with self.client("robot-1") as c:
            with c.frames("room", "rubi-1", "head") as cam:
                cam.send(b"\xff\xd8\xff")
            (result,) = list(cam.results())
        self.assertIsInstance(result.error, rubi_client.FailedPreconditionError)
        self.assertIn("face services are disabled", result.error.message)


@unittest.skipUnless(os.path.exists(HAPROXY), "haproxy not installed (scripts/setup.sh)")
class BalancerTest(unittest.TestCase):
    """Two replicas behind deploy/haproxy: the client's `rubi-episode-id` keeps episodes home."""

    @classmethod
    def setUpClass(cls):
        cls.procs = []
        ports = []
        for i in range(2):
            proc, _, port = run_rubid("replica%d" % i)
            cls.procs.append(proc)
            ports.append(port)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            lb_port = s.getsockname()[1]
        env = {k: v for k, v in os.environ.items() if not k.startswith("RUBI_")}
        env.update({"RUBI_LB_LISTEN": "127.0.0.1:%d" % lb_port,
                    "RUBI_REPLICA_1": "127.0.0.1:%d" % ports[0],
                    "RUBI_REPLICA_2": "127.0.0.1:%d" % ports[1], "RUBI_LB_STATS_LISTEN": ""})
        cls.lb_log = open(os.path.join(TMP, "haproxy.log"), "w+")
        LOGS.append(cls.lb_log)
        cls.lb = subprocess.Popen([HAPROXY, "-db", "-f", HAPROXY_CFG], env=env,
                                  stdout=cls.lb_log, stderr=subprocess.STDOUT)
        cls.procs.append(cls.lb)
        cls.client = rubi_client.Client("127.0.0.1:%d" % lb_port, timeout=5)
        # Wait until round robin uses both replicas (HAProxy's health checks).
        seen, deadline = set(), time.time() + 30
        while time.time() < deadline and len(seen) < 2:
            try:
                with cls.client.episode("pytoys", arm="right") as ep:
                    seen.add(ep.id[3:11])  # the replica's instance
            except rubi_client.RubiError:
                pass
            time.sleep(0.1)
        if len(seen) < 2:
            raise RuntimeError("the balancer never used both replicas: " +
                               base.read_log(cls.lb_log))

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        for p in cls.procs:
            stop(p)

    def test_episodes_stay_on_their_replica(self):
        instances = set()
        for seed in range(12):
            with self.client.episode("pytoys", arm="right", policy="infogain", max_steps=3,
                                     seed=seed, initial_wrist_angle=1.0) as ep:
                instances.add(ep.id[3:11])
                angle = ep.first_action.target_angle
                while not ep.done:
                    obs = ep.observe(angle, belief=[0.1, 0.2, 0.7])
                    if not obs.done:
                        angle = obs.next_action.target_angle
            self.assertEqual(ep.summary.steps, 3)
        self.assertEqual(len(instances), 2)


@unittest.skipUnless(HAVE_FACES, FACES_SKIP)
class ClassroomTest(unittest.TestCase):
    """Enrolment, an activity, frame streams and analytics (face-api weights needed)."""

    CLASSROOM, ROBOT = "py-room", "rubi-py"

    @classmethod
    def setUpClass(cls):
        cls.proc, cls.log, port = run_rubid(
            "faces", ["--faceapi-dir", FACEAPI, "--face-workers", "1"], timeout=30)
        cls.client = rubi_client.Client("127.0.0.1:%d" % port, timeout=30)
        cls.photos = os.path.join(TMP, "photos")
        # sample2 shows one face; sample1 two.
        os.makedirs(os.path.join(cls.photos, "Ada"))
        shutil.copy(os.path.join(DEMO_DIR, "sample2.jpg"),
                    os.path.join(cls.photos, "Ada", "front.JPG"))
        with open(os.path.join(cls.photos, "Ada", "notes.txt"), "w") as f:
            f.write("not a photo\n")
        os.makedirs(os.path.join(cls.photos, "group"))
        shutil.copy(os.path.join(DEMO_DIR, "sample2.jpg"),
                    os.path.join(cls.photos, "group", "a.jpg"))
        shutil.copy(os.path.join(DEMO_DIR, "sample1.jpg"),
                    os.path.join(cls.photos, "group", "b.jpg"))
        os.makedirs(os.path.join(cls.photos, "empty"))
        with open(os.path.join(DEMO_DIR, "sample2.jpg"), "rb") as f:
            cls.jpeg = f.read()

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        stop(cls.proc)

    def test_1_enroll_folder(self):
        c = self.client
        with self.assertRaises(rubi_client.NotFoundError):
            c.start_activity(self.CLASSROOM, self.ROBOT, "Bus Song")  # nobody enrolled yet
        ada = c.enroll_folder(self.CLASSROOM, "Ada", os.path.join(self.photos, "Ada"))
        self.assertIsInstance(ada, rubi_client.Person)
        self.assertRegex(ada.person_id, r"^p_\d+$")
        self.assertEqual((ada.name, ada.role, ada.num_images), ("Ada", "toddler", 1))
        self.assertEqual([p.person_id for p in c.people(self.CLASSROOM)], [ada.person_id])
        ClassroomTest.ada = ada

        with self.assertRaises(rubi_client.AlreadyExistsError):
            c.enroll_folder(self.CLASSROOM, "Ada", os.path.join(self.photos, "Ada"))
        with self.assertRaises(rubi_client.InvalidArgumentError) as ctx:
            c.enroll_folder(self.CLASSROOM, "Group", os.path.join(self.photos, "group"))
        self.assertIn("images[1]", ctx.exception.message)
        self.assertIn("1=b.jpg", str(ctx.exception))  # which file rubid's index names
        self.assertEqual(len(c.people(self.CLASSROOM)), 1)  # nothing stored on error
        with self.assertRaises(ValueError):
            c.enroll_folder(self.CLASSROOM, "Nobody", os.path.join(self.photos, "empty"))

    def test_2_stream_drop_newest(self):
        """A full queue refuses new frames; every accepted frame is answered, in order."""
        with self.client.activity(self.CLASSROOM, self.ROBOT, "Bus Song", "song") as activity:
            self.assertRegex(activity, r"^a_\d+$")
            with self.client.frames(self.CLASSROOM, self.ROBOT, "head", queue_size=1,
                                    policy=rubi_client.DROP_NEWEST,
                                    server_drop_policy="wait") as cam:
                sent = [cam.send(self.jpeg) for _ in range(25)]
                self.assertLessEqual(cam.queued, 1)
            accepted = [s for s in sent if s is not None]
            results = list(cam.results())
        self.assertEqual(sent[0], 1)
        self.assertGreater(cam.dropped, 0)  # rubid takes ~0.1 s a frame; 25 came at once
        self.assertEqual(cam.dropped, 25 - len(accepted))
        self.assertEqual([r.sequence for r in results], accepted)
        self.assertEqual(cam.server_dropped, 0)
        for r in results:
            self.assertTrue(r.ok, r.error)
            self.assertEqual(r.camera_id, "head")
            self.assertEqual(r.dropped_before, 0)
            self.assertEqual(len(r.faces), 1)
            self.assertTrue(r.faces[0].known)
            self.assertEqual(r.faces[0].person_id, self.ada.person_id)
            self.assertAlmostEqual(sum(r.faces[0].expressions.values()), 1.0, places=4)
        ClassroomTest.activity_id = activity

    def test_3_stream_block(self):
        """BLOCK: send() waits for room; every frame is analysed; a bad one answered in-stream."""
        with self.client.activity(self.CLASSROOM, self.ROBOT, "Clean Up", "game"):
            with self.client.frames(self.CLASSROOM, self.ROBOT, "chest", queue_size=1) as cam:
                got = []
                for i in range(8):
                    frame = self.jpeg if i != 3 else self.jpeg[:len(self.jpeg) // 2]
                    self.assertEqual(cam.send(frame), i + 1)
                    self.assertLessEqual(cam.queued, 1)
                    got += cam.poll()
            got += list(cam.results())
        self.assertEqual(cam.dropped, 0)
        self.assertEqual(cam.sent, 8)
        self.assertEqual([r.sequence for r in got], list(range(1, 9)))
        bad = got[3]
        self.assertIsInstance(bad.error, rubi_client.InvalidArgumentError)
        self.assertIn("JPEG is truncated", bad.error.message)
        self.assertTrue(all(r.ok and len(r.faces) == 1 for i, r in enumerate(got) if i != 3))

    def test_4_raw_pixels(self):
        try:
            import numpy
        except ImportError:
            numpy = None
        from rubi_client.v1 import perception_pb2
        frames = [perception_pb2.Image(raw=perception_pb2.RawImage(
            width=8, height=6, format=perception_pb2.PIXEL_FORMAT_GRAY8, pixels=b"\0" * 48))]

        class Pixels:
            """What rubi_client reads of an OpenCV/numpy image: shape, dtype, tobytes()."""
            shape, dtype = (6, 8, 3), "uint8"

            def tobytes(self):
                return bytes(range(144))

        image = rubi_client.to_image(Pixels(), encode=None)
        self.assertEqual((image.raw.width, image.raw.height, len(image.raw.pixels)), (8, 6, 144))
        self.assertEqual(image.raw.format, perception_pb2.PIXEL_FORMAT_BGR8)
        self.assertEqual(rubi_client.to_image(Pixels(), color="rgb", encode=None).raw.format,
                         perception_pb2.PIXEL_FORMAT_RGB8)
        frames.append(image)
        if numpy is not None:
            frames.append(numpy.zeros((6, 8, 3), dtype=numpy.uint8))
        with self.client.frames(self.CLASSROOM, self.ROBOT, "arm") as cam:
            for f in frames:
                cam.send(f)
        results = list(cam.results())
        self.assertEqual([(r.width, r.height, len(r.faces), r.ok) for r in results],
                         [(8, 6, 0, True)] * len(frames))

    def test_5_analytics_as_dicts(self):
        c = self.client
        acts = c.activities(self.CLASSROOM)
        self.assertEqual([a["name"] for a in acts], ["Bus Song", "Clean Up"])
        self.assertEqual(acts[0]["kind"], "ACTIVITY_KIND_SONG")
        self.assertIsInstance(acts[0]["num_sightings"], int)
        self.assertGreater(acts[0]["num_sightings"], 0)

        gram = c.rubigram(self.CLASSROOM)
        self.assertIsInstance(gram, dict)
        self.assertEqual(gram["total_intervals"], 2)
        self.assertEqual([n["person_id"] for n in gram["nodes"]], [self.ada.person_id])
        self.assertEqual(gram["nodes"][0]["name"], "Ada")
        self.assertEqual(gram["nodes"][0]["p"], 1.0)
        self.assertEqual(gram["edges"], [])  # present although empty

        prefs = c.preferences(self.CLASSROOM)
        self.assertEqual(prefs["channel"], "EXPRESSION_CHANNEL_JOY")
        names = sorted(a["name"] for a in prefs["activities"])
        self.assertEqual(names, ["Bus Song", "Clean Up"])
        for a in prefs["activities"]:
            self.assertIsInstance(a["faces_seen"], int)  # uint64, not JSON's string
            self.assertGreater(a["faces_seen"], 0)

        tl = c.timeline(self.CLASSROOM, "Bus Song", bin_width_seconds=60)
        self.assertEqual(tl["activity_name"], "Bus Song")
        self.assertEqual(tl["trials"], 1)
        self.assertEqual(tl["bins"][0]["start_offset_seconds"], 0.0)
        self.assertIsInstance(tl["bins"][0]["sightings"], int)
        self.assertTrue(0.0 <= tl["bins"][0]["mean"] <= 1.0)

        with self.assertRaises(rubi_client.NotFoundError):
            c.timeline(self.CLASSROOM, "No Such Song")
        with self.assertRaises(rubi_client.InvalidArgumentError):
            c.timeline(self.CLASSROOM, "Bus Song", bin_width_seconds=-1)

        ended = c.end_activity(c.start_activity(self.CLASSROOM, self.ROBOT, "Idle", "idle"))
        self.assertEqual(ended["kind"], "ACTIVITY_KIND_IDLE")
        self.assertIn("end_time", ended)
        with self.assertRaises(rubi_client.FailedPreconditionError):
            c.end_activity(ended["activity_id"])

    def test_6_examples(self):
        room = "py-room-examples"
        root = os.path.join(TMP, "example-people")
        os.makedirs(os.path.join(root, "Bea"))
        shutil.copy(os.path.join(DEMO_DIR, "sample2.jpg"), os.path.join(root, "Bea", "1.jpg"))
        out = run_example("enroll.py", "--target", self.client.target, "--classroom", room, root)
        self.assertRegex(out, r"enrolled Bea as p_\d+ from 1 photos")
        self.assertIn("%s now has 1 people" % room, out)
        out = run_example("enroll.py", "--target", self.client.target, "--classroom", room, root)
        self.assertNotIn("enrolled Bea", out)  # already there: skipped

        frames = os.path.join(TMP, "example-frames")
        os.makedirs(frames)
        for i in range(3):
            shutil.copy(os.path.join(DEMO_DIR, "sample2.jpg"),
                        os.path.join(frames, "%02d.jpg" % i))
        out = run_example("robot_frames.py", "--target", self.client.target, "--classroom", room,
                          "--robot", "rubi-ex", "--folder", frames, "--fps", "0",
                          "--activity", "Example Song")
        for i in range(1, 4):
            self.assertIn("frame %d: 1 faces ['Bea']" % i, out)
        self.assertIn("sent 3, dropped here 0", out)
        acts = self.client.activities(room)
        self.assertEqual([a["name"] for a in acts], ["Example Song"])
        self.assertIn("end_time", acts[0])
        self.assertEqual(acts[0]["num_sightings"], 3)


if __name__ == "__main__":
    unittest.main(verbosity=2)
