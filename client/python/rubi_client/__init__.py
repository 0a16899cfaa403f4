"""rubi_client: the robot side of rubi in Python.

    import rubi_client
    with rubi_client.Client("127.0.0.1:50051") as rubi:
        with rubi.episode("toys", arm="right") as ep:
            obs = ep.observe(1.0, belief=[0.1, 0.2, 0.7])
        with rubi.frames("room1", "rubi-1", "head") as cam:
            cam.send(jpeg_bytes)

Depends only on grpcio and protobuf. The generated messages and stubs are
in rubi_client.v1 (e.g. rubi_client.v1.perception_pb2).
"""
from .client import EPISODE_ID_METADATA, Client, Episode
from .errors import (AbortedError, AlreadyExistsError, CancelledError, DeadlineExceededError,
                     FailedPreconditionError, InternalError, InvalidArgumentError, NotFoundError,
                     PermissionDeniedError, ResourceExhaustedError, RubiError,
                     UnauthenticatedError, UnavailableError, UnimplementedError)
from .frames import BLOCK, DROP_NEWEST, DROP_OLDEST, FrameStream, to_image
from .types import (Action, EpisodeSummary, Face, FrameResult, LabelProbability, Observation,
                    Person)

__version__ = "0.1.0"

__all__ = [
    "Client", "Episode", "FrameStream", "to_image", "EPISODE_ID_METADATA",
    "BLOCK", "DROP_OLDEST", "DROP_NEWEST",
    "Action", "EpisodeSummary", "Face", "FrameResult", "LabelProbability", "Observation", "Person",
    "RubiError", "AbortedError", "AlreadyExistsError", "CancelledError", "DeadlineExceededError",
    "FailedPreconditionError", "InternalError", "InvalidArgumentError", "NotFoundError",
    "PermissionDeniedError", "ResourceExhaustedError", "UnauthenticatedError",
    "UnavailableError", "UnimplementedError",
]
