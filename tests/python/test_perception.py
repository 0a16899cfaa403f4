#!/usr/bin/python3
"""rubi.v1.Perception and rubi.v1.People from a foreign (Python grpcio) client.

Generates stubs for perception.proto and people.proto from $RUBI_PROTO_DIR the
way test_python_client.py does, starts $RUBID on 127.0.0.1:0 with an in-memory
store, analyses a face-api demo photo (7 expression channels summing to 1, 68
landmarks, a sighting id), and checks error codes. Skips when the face-api
weights are not installed (scripts/fetch-face-models.sh).

Run: RUBID=build/server/rubid RUBI_PROTO_DIR=proto /usr/bin/python3 tests/python/test_perception.py
"""
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_python_client as base  # noqa: E402  (model writer, stub generation)

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FACEAPI = os.path.join(REPO, "var", "models", "face-api")
DEMO = os.path.join(REPO, "var", "models", "face-api-demo", "sample1.jpg")
HAVE_MODELS = os.path.exists(
    os.path.join(FACEAPI, "face_landmark_68_model-weights_manifest.json")) and os.path.exists(DEMO)


def generate_face_stubs(proto_dir, out_dir):
    protoc = shutil.which("protoc")
    plugin = shutil.which("grpc_python_plugin")
    protos = [os.path.join(proto_dir, "rubi", "v1", n) for n in ("perception.proto", "people.proto")]
    if protoc and plugin:
        rc = subprocess.call([protoc, "--plugin=protoc-gen-grpc_python=" + plugin, "-I", proto_dir,
                              "--python_out", out_dir, "--grpc_python_out", out_dir] + protos)
    else:
        from grpc_tools import protoc as grpc_protoc
        rc = grpc_protoc.main(["grpc_tools.protoc", "-I", proto_dir, "--python_out", out_dir,
                               "--grpc_python_out", out_dir] + protos)
    if rc != 0:
        raise RuntimeError("generating Python stubs for %s failed with %d" % (protos, rc))
    sys.path.insert(0, out_dir)


@unittest.skipUnless(HAVE_MODELS, "face-api weights missing; run scripts/fetch-face-models.sh")
class PerceptionPythonTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        for var in ("RUBID", "RUBI_PROTO_DIR"):
            if not os.environ.get(var):
                raise RuntimeError("set %s (ctest does)" % var)
        cls.tmp = tempfile.mkdtemp(prefix="rubi_py_faces_")
        generate_face_stubs(os.environ["RUBI_PROTO_DIR"], cls.tmp)
        global grpc, pb, pb_grpc, ppb, ppb_grpc
        import grpc
        from rubi.v1 import perception_pb2 as pb
        from rubi.v1 import perception_pb2_grpc as pb_grpc
        from rubi.v1 import people_pb2 as ppb
        from rubi.v1 import people_pb2_grpc as ppb_grpc

        model_dir = os.path.join(cls.tmp, "pytoys")
        base.write_model(model_dir)
        cls.proc, cls.log, port = base.start_rubid(
            cls.tmp, model_dir, ["--faceapi-dir", FACEAPI, "--face-workers", "1"], timeout=30)
        cls.channel = grpc.insecure_channel("127.0.0.1:%d" % port, options=[
            ("grpc.max_send_message_length", 16 << 20)])
        cls.stub = pb_grpc.PerceptionStub(cls.channel)
        cls.people = ppb_grpc.PeopleStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        if getattr(cls, "proc", None) and cls.proc.poll() is None:
            cls.proc.send_signal(signal.SIGTERM)
            try:
                cls.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                cls.proc.kill()
                cls.proc.wait()
        if getattr(cls, "channel", None):
            cls.channel.close()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def frame(self, image, **kw):
        f = pb.Frame(image=image, camera_id="cam-py", robot_id="rubi-py",
                     classroom_id=kw.pop("classroom", "py-room"), sequence=kw.pop("sequence", 7))
        f.capture_time.GetCurrentTime()
        return f

    def test_1_analyze_demo_photo(self):
        with open(DEMO, "rb") as fh:
            jpeg = fh.read()
        a = self.stub.AnalyzeFrame(self.frame(pb.Image(encoded=jpeg)), timeout=60)
        self.assertEqual(a.sequence, 7)
        self.assertEqual(a.camera_id, "cam-py")
        self.assertGreaterEqual(len(a.faces), 1)
        for face in a.faces:
            e = face.expressions
            channels = [e.anger, e.disgust, e.fear, e.joy, e.sadness, e.surprise, e.neutral]
            for c in channels:
                self.assertGreaterEqual(c, 0.0)
                self.assertLessEqual(c, 1.0)
            self.assertAlmostEqual(sum(channels), 1.0, places=4)
            self.assertEqual(len(face.landmarks), 68)
            self.assertFalse(face.identity.known)
            self.assertTrue(face.sighting_id.startswith("s_"))
            self.assertGreater(face.box.width, 0)
        self.assertGreater(a.timings.total_ms, 0)

    def test_2_errors(self):
        with open(DEMO, "rb") as fh:
            jpeg = fh.read()
        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.AnalyzeFrame(self.frame(pb.Image(encoded=jpeg[:len(jpeg) // 2])), timeout=10)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("JPEG is truncated", ctx.exception.details())

        raw = pb.RawImage(width=4, height=4, format=pb.PIXEL_FORMAT_RGB8, pixels=b"\0" * 47)
        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.AnalyzeFrame(self.frame(pb.Image(raw=raw)), timeout=10)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("has 47 bytes but width 4 x height 4 x 3 channels", ctx.exception.details())

        bomb = (b"\xFF\xD8\xFF\xC0\x00\x11\x08\xEA\x60\xEA\x60\x03\x01\x22\x00\x02\x11\x01\x03"
                b"\x11\x01\xFF\xD9")
        with self.assertRaises(grpc.RpcError) as ctx:
            self.stub.AnalyzeFrame(self.frame(pb.Image(encoded=bomb)), timeout=10)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.RESOURCE_EXHAUSTED)
        self.assertIn("faces.max_pixels", ctx.exception.details())

        with self.assertRaises(grpc.RpcError) as ctx:
            self.people.DeletePerson(ppb.DeletePersonRequest(person_id="p_424242"), timeout=10)
        self.assertEqual(ctx.exception.code(), grpc.StatusCode.NOT_FOUND)

        # Still serving.
        raw = pb.RawImage(width=4, height=4, format=pb.PIXEL_FORMAT_GRAY8, pixels=b"\0" * 16)
        a = self.stub.AnalyzeFrame(self.frame(pb.Image(raw=raw)), timeout=10)
        self.assertEqual((a.width, a.height, len(a.faces)), (4, 4, 0))

    def test_3_stream(self):
        with open(DEMO, "rb") as fh:
            jpeg = fh.read()

        def frames():
            for i in range(1, 4):
                f = self.frame(pb.Image(encoded=jpeg), sequence=i)
                f.drop_policy = pb.DROP_POLICY_WAIT
                yield f

        got = list(self.stub.StreamFrames(frames(), timeout=120))
        self.assertEqual([a.sequence for a in got], [1, 2, 3])
        self.assertTrue(all(a.dropped_before == 0 for a in got))


if __name__ == "__main__":
    unittest.main(verbosity=2)
