"""Messages and stubs generated from proto/rubi/v1/*.proto (generate_stubs.py).

`from rubi_client.v1 import perception_pb2` gives the raw messages for calls
the typed API does not wrap; `Client.channel` is the channel to build stubs on.
"""
