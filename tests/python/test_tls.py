#!/usr/bin/python3
"""A foreign (Python grpcio) client against rubid over TLS.

Makes a CA, a server certificate for 127.0.0.1 and a client certificate with
`$RUBICTL tls new-ca / new-server / new-client` (the commands the docs give a
teacher), starts $RUBID with --tls-cert-file/--tls-key-file, and checks that a
channel from grpc.ssl_channel_credentials(root_certificates=CA) makes real
calls while a plaintext channel and a channel trusting another CA fail with
UNAVAILABLE. MutualTlsTest adds --tls-client-ca-file: without a client
certificate the call fails, with the CA-signed one it succeeds.

Run: RUBID=build/server/rubid RUBICTL=build/client/rubictl RUBI_PROTO_DIR=proto \
    /usr/bin/python3 tests/python/test_tls.py
"""
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_python_client as base  # noqa: E402  (model writer, stubs, rubid launcher)


def rubictl(*args):
    """Runs $RUBICTL with `args`; raises with its output when it fails."""
    proc = subprocess.run([os.environ["RUBICTL"], *args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError("rubictl %s failed (%d): %s%s" % (
            " ".join(args), proc.returncode, proc.stdout, proc.stderr))
    return proc.stdout


def read(path):
    with open(path, "rb") as f:
        return f.read()


class TlsTest(unittest.TestCase):
    MUTUAL = False

    @classmethod
    def setUpClass(cls):
        for var in ("RUBID", "RUBICTL", "RUBI_PROTO_DIR"):
            if not os.environ.get(var):
                raise RuntimeError("set %s (ctest does)" % var)
        cls.tmp = tempfile.mkdtemp(prefix="rubi_py_tls_")
        base.generate_stubs(os.environ["RUBI_PROTO_DIR"], cls.tmp)
        global grpc, pb, pb_grpc
        import grpc
        from rubi.v1 import active_recognition_pb2 as pb
        from rubi.v1 import active_recognition_pb2_grpc as pb_grpc
        model_dir = os.path.join(cls.tmp, "pytoys")
        base.write_model(model_dir)

        p = lambda name: os.path.join(cls.tmp, name)  # noqa: E731
        rubictl("tls", "new-ca", "--out-cert", p("ca.crt"), "--out-key", p("ca.key"))
        rubictl("tls", "new-ca", "--name", "another CA", "--out-cert", p("other.crt"),
                "--out-key", p("other.key"))
        out = rubictl("tls", "new-server", "--ca-cert", p("ca.crt"), "--ca-key", p("ca.key"),
                      "--host", "127.0.0.1", "--out-cert", p("server.crt"),
                      "--out-key", p("server.key"))
        assert "IP:127.0.0.1" in out, out
        rubictl("tls", "new-client", "--ca-cert", p("ca.crt"), "--ca-key", p("ca.key"),
                "--name", "py-robot", "--out-cert", p("client.crt"), "--out-key", p("client.key"))
        cls.ca, cls.other_ca = read(p("ca.crt")), read(p("other.crt"))
        cls.client_cert, cls.client_key = read(p("client.crt")), read(p("client.key"))

        args = ["--tls-cert-file", p("server.crt"), "--tls-key-file", p("server.key")]
        if cls.MUTUAL:
            args += ["--tls-client-ca-file", p("ca.crt")]
        cls.proc, cls.log, port = base.start_rubid(cls.tmp, model_dir, args)
        cls.target = "127.0.0.1:%d" % port
        cls.channels = []

    @classmethod
    def tearDownClass(cls):
        for channel in getattr(cls, "channels", []):
            channel.close()
        if getattr(cls, "proc", None) and cls.proc.poll() is None:
            cls.proc.kill()
            cls.proc.wait()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def model_names(self, channel):
        """The models GetModelInfo lists, or the gRPC status code it failed with."""
        self.channels.append(channel)
        stub = pb_grpc.ActiveRecognitionStub(channel)
        try:
            return [m.name for m in stub.GetModelInfo(pb.GetModelInfoRequest(), timeout=5).models]
        except grpc.RpcError as e:
            return e.code()

    def tls_channel(self, root, **client):
        return grpc.secure_channel(self.target, grpc.ssl_channel_credentials(
            root_certificates=root, **client))

    def client_identity(self):
        return {"private_key": self.client_key, "certificate_chain": self.client_cert}

    def test_trusted_ca_makes_calls(self):
        # Under mutual TLS the client also presents its certificate.
        extra = self.client_identity() if self.MUTUAL else {}
        self.assertEqual(self.model_names(self.tls_channel(self.ca, **extra)), ["pytoys"])
        self.assertIn("tls: /O=rubi/CN=127.0.0.1, names [IP:127.0.0.1]", base.read_log(self.log))

    def test_plaintext_channel_is_unavailable(self):
        self.assertEqual(self.model_names(grpc.insecure_channel(self.target)),
                         grpc.StatusCode.UNAVAILABLE)

    def test_another_ca_is_unavailable(self):
        extra = self.client_identity() if self.MUTUAL else {}
        self.assertEqual(self.model_names(self.tls_channel(self.other_ca, **extra)),
                         grpc.StatusCode.UNAVAILABLE)


class MutualTlsTest(TlsTest):
    MUTUAL = True

    def test_client_without_certificate_is_unavailable(self):
        self.assertEqual(self.model_names(self.tls_channel(self.ca)),
                         grpc.StatusCode.UNAVAILABLE)


if __name__ == "__main__":
    unittest.main(verbosity=2)
