"""Client: one channel to rubid, the typed calls robot code needs."""
from __future__ import annotations

import collections
import os
import re
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import grpc
from google.protobuf import json_format
from google.protobuf.descriptor import FieldDescriptor

from . import errors
from .frames import BLOCK, FrameStream, to_image
from .types import Action, EpisodeSummary, Observation, Person
from .v1 import (active_recognition_pb2 as ar_pb2, active_recognition_pb2_grpc as ar_grpc,
                 analytics_pb2, analytics_pb2_grpc, classroom_pb2, classroom_pb2_grpc,
                 people_pb2, people_pb2_grpc, perception_pb2, perception_pb2_grpc)

PathLike = Union[str, "os.PathLike[str]"]

#: Request metadata a load balancer routes an episode's calls on
#: (deploy/haproxy): rubid's StartEpisode answers with it as a response header.
EPISODE_ID_METADATA = "rubi-episode-id"
_HEADER_SAFE = re.compile(r"^[0-9a-z_]{1,64}$")

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")

_ARMS = {"left": ar_pb2.ARM_LEFT, "right": ar_pb2.ARM_RIGHT}
_BELIEF_UPDATES = {None: ar_pb2.BELIEF_UPDATE_UNSPECIFIED,
                   "naive_bayes": ar_pb2.BELIEF_UPDATE_NAIVE_BAYES,
                   "dirichlet": ar_pb2.BELIEF_UPDATE_DIRICHLET}
_ROLES = {"toddler": people_pb2.ROLE_TODDLER, "adult": people_pb2.ROLE_ADULT,
          "teacher": people_pb2.ROLE_TEACHER}
_KINDS = {"song": classroom_pb2.ACTIVITY_KIND_SONG, "game": classroom_pb2.ACTIVITY_KIND_GAME,
          "give_and_take": classroom_pb2.ACTIVITY_KIND_GIVE_AND_TAKE,
          "idle": classroom_pb2.ACTIVITY_KIND_IDLE}
_CHANNELS = {n: getattr(analytics_pb2, "EXPRESSION_CHANNEL_" + n.upper()) for n in (
    "anger", "disgust", "fear", "joy", "sadness", "surprise", "neutral")}
_WEIGHTINGS = {"intervals": analytics_pb2.RUBIGRAM_WEIGHTING_INTERVALS,
               "seconds": analytics_pb2.RUBIGRAM_WEIGHTING_SECONDS}


def _choice(table: Dict[Any, int], value: Any, what: str) -> int:
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if value not in table:
        raise ValueError("%s is one of %s, not %r"
                         % (what, ", ".join(str(k) for k in table if k is not None), value))
    return table[value]


_INT64_TYPES = {FieldDescriptor.TYPE_INT64, FieldDescriptor.TYPE_UINT64,
                FieldDescriptor.TYPE_SINT64, FieldDescriptor.TYPE_FIXED64,
                FieldDescriptor.TYPE_SFIXED64}


def _ints(descriptor, d: Dict[str, Any]) -> Dict[str, Any]:
    """JSON renders 64-bit integers as strings; plain dicts get Python ints back."""
    for f in descriptor.fields:
        if f.name not in d:
            continue
        v = d[f.name]
        repeated = f.label == FieldDescriptor.LABEL_REPEATED
        if f.type in _INT64_TYPES:
            d[f.name] = [int(x) for x in v] if repeated else int(v)
        elif (f.type == FieldDescriptor.TYPE_MESSAGE and not f.message_type.GetOptions().map_entry
              and f.message_type.full_name.startswith("rubi.")):
            d[f.name] = ([_ints(f.message_type, x) for x in v] if repeated
                         else _ints(f.message_type, v))
    return d


def _to_dict(message) -> Dict[str, Any]:
    """MessageToDict with the proto field names, zero values included, 64-bit ints as ints.

    Enums are their names ("ACTIVITY_KIND_SONG"), timestamps RFC 3339 strings.
    """
    try:
        d = json_format.MessageToDict(message, preserving_proto_field_name=True,
                                      including_default_value_fields=True)
    except TypeError:  # protobuf >= 5.26 renamed the option
        d = json_format.MessageToDict(message, preserving_proto_field_name=True,
                                      always_print_fields_with_no_presence=True)
    return _ints(message.DESCRIPTOR, d)


def _read(path: PathLike) -> bytes:
    with open(path, "rb") as f:
        return f.read()


# ---------------------------------------------------------------- metadata
_Details = collections.namedtuple(
    "_Details", ("method", "timeout", "metadata", "credentials", "wait_for_ready", "compression"))


class _CallDetails(_Details, grpc.ClientCallDetails):
    pass


class _BearerInterceptor(grpc.UnaryUnaryClientInterceptor, grpc.UnaryStreamClientInterceptor,
                         grpc.StreamUnaryClientInterceptor, grpc.StreamStreamClientInterceptor):
    """Adds `authorization: Bearer <token>` to every call of the channel.

    An interceptor rather than call credentials: gRPC refuses call
    credentials on a plaintext channel, and rubid on a classroom LAN may
    run without TLS (as the C++ client does, client/rubi_client.h).
    """

    def __init__(self, token: str) -> None:
        self._pair = ("authorization", "Bearer " + token)

    def _details(self, d):
        metadata = list(d.metadata or ()) + [self._pair]
        return _CallDetails(d.method, d.timeout, metadata, d.credentials,
                            getattr(d, "wait_for_ready", None), getattr(d, "compression", None))

    def intercept_unary_unary(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_unary_stream(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_stream_unary(self, continuation, details, request_iterator):
        return continuation(self._details(details), request_iterator)

    def intercept_stream_stream(self, continuation, details, request_iterator):
        return continuation(self._details(details), request_iterator)


# ---------------------------------------------------------------- episodes
class Episode:
    """One active-recognition episode (StartEpisode ... EndEpisode).

    Made by Client.episode(); as a context manager it starts on enter and
    always ends on exit, also when the block raises. observe() sends one
    observation and returns rubid's Observation. Every Observe and EndEpisode
    carries the `rubi-episode-id` metadata that StartEpisode's response
    header named (the episode id), so a load balancer keeps the episode on
    the replica that holds it.

    After start: id, num_labels, policy, max_steps, min_angle, max_angle,
    idle_timeout_seconds and first_action (an Action, or None). After end:
    summary (an EpisodeSummary). last is the latest Observation.
    """

    def __init__(self, client: "Client", request: ar_pb2.StartEpisodeRequest) -> None:
        self._client = client
        self._request = request
        self.id: str = ""
        self.affinity: str = ""
        """The `rubi-episode-id` value sent with Observe and EndEpisode ("" = none)."""
        self.first_action: Optional[Action] = None
        self.last: Optional[Observation] = None
        self.summary: Optional[EpisodeSummary] = None
        self.step = 0
        self.ended = False
        self.end_error: Optional[errors.RubiError] = None
        """Why EndEpisode failed on an exit caused by an exception (that exception wins)."""

    def start(self) -> "Episode":
        """StartEpisode (done by the context manager's enter)."""
        if self.id:
            raise RuntimeError("episode %s already started" % self.id)
        r, call = self._client._unary_with_call(
            self._client._ar.StartEpisode, self._request, "rubi.v1.ActiveRecognition/StartEpisode")
        self.id = r.episode_id
        header = dict(call.initial_metadata() or ()).get(EPISODE_ID_METADATA, "")
        affinity = header or r.episode_id
        # Only a value that can be a header (as the C++ client); rubid names a bad id itself.
        self.affinity = affinity if _HEADER_SAFE.match(affinity) else ""
        self.num_labels = r.num_labels
        self.policy = r.policy
        self.max_steps = r.max_steps
        self.min_angle, self.max_angle = r.min_angle, r.max_angle
        self.idle_timeout_seconds = r.idle_timeout_seconds
        self.first_action = Action.from_pb(r.first_action) if r.HasField("first_action") else None
        return self

    def _metadata(self) -> Tuple[Tuple[str, str], ...]:
        return ((EPISODE_ID_METADATA, self.affinity),) if self.affinity else ()

    @property
    def done(self) -> bool:
        return self.last is not None and self.last.done

    def observe(self, wrist_angle: float, belief: Optional[Sequence[float]] = None, *,
                image: Any = None, bbox: Optional[Tuple[float, float, float, float]] = None,
                top_k: int = 0, include_posterior: bool = False,
                check_step: bool = True) -> Observation:
        """Sends one observation taken at `wrist_angle` (radians); returns the next Observation.

        Exactly one of belief (a probability vector over the model's labels,
        any positive scale) and image (JPEG/PNG bytes, a path or an image
        array; the model must accept images), with an optional object bbox
        (x, y, width, height). check_step sends the step number, so rubid
        refuses (AbortedError) an observation another client slipped in.
        """
        if not self.id:
            raise RuntimeError("start the episode first (use it as a context manager)")
        if (belief is None) == (image is None):
            raise ValueError("pass exactly one of belief and image")
        req = ar_pb2.ObserveRequest(episode_id=self.id, wrist_angle=wrist_angle,
                                    step=self.step + 1 if check_step else 0, top_k=top_k,
                                    include_posterior=include_posterior)
        if belief is not None:
            req.belief.probabilities.extend(belief)
        else:
            req.image.image.CopyFrom(to_image(image))
            if bbox is not None:
                x, y, w, h = bbox
                req.image.bbox.x, req.image.bbox.y = x, y
                req.image.bbox.width, req.image.bbox.height = w, h
        r = self._client._unary(self._client._ar.Observe, req,
                                "rubi.v1.ActiveRecognition/Observe", self._metadata())
        self.step = r.step
        self.last = Observation.from_pb(r)
        return self.last

    def end(self) -> EpisodeSummary:
        """EndEpisode (done by the context manager's exit); returns the summary."""
        if self.ended:
            assert self.summary is not None
            return self.summary
        r = self._client._unary(self._client._ar.EndEpisode,
                                ar_pb2.EndEpisodeRequest(episode_id=self.id),
                                "rubi.v1.ActiveRecognition/EndEpisode", self._metadata())
        self.ended = True
        self.summary = EpisodeSummary.from_pb(r.summary)
        return self.summary

    def __enter__(self) -> "Episode":
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.ended or not self.id:
            return
        if exc_type is None:
            self.end()
            return
        try:  # the block's exception is what the caller needs to see
            self.end()
        except errors.RubiError as end_error:
            self.end_error = end_error


# ---------------------------------------------------------------- client
class Client:
    """A connection to rubid for robot code.

        with rubi_client.Client("10.0.0.5:50051", token=TOKEN) as rubi:
            with rubi.episode("toys", arm="right") as ep:
                obs = ep.observe(0.0, belief=[0.2, 0.5, 0.3])

    target: host:port of rubid (or of the load balancer in front of replicas).
    token: a credential's token, sent on every call as `authorization: Bearer`.
    tls_ca: PEM bytes, or the path of a PEM file, of the CA that signed
      rubid's certificate; turns TLS on (tls=True alone uses gRPC's default roots).
    tls_cert, tls_key: client certificate and key (PEM bytes or paths) for mutual TLS.
    server_name: the name to check rubid's certificate against when target
      is an address (e.g. "rubi.school.lan").
    timeout: seconds every unary call may take (enrolment gets enroll_timeout).
    max_message_bytes: largest message sent or received (rubid's default: 16 MiB).

    Every failed call raises a RubiError subclass (errors.NotFoundError, ...)
    carrying the gRPC code and rubid's message. A Client is thread-safe;
    share one per process.
    """

    def __init__(self, target: str = "127.0.0.1:50051", token: Optional[str] = None,
                 tls_ca: Union[bytes, PathLike, None] = None, timeout: float = 10.0, *,
                 tls: Optional[bool] = None, tls_cert: Union[bytes, PathLike, None] = None,
                 tls_key: Union[bytes, PathLike, None] = None, server_name: Optional[str] = None,
                 enroll_timeout: float = 120.0, max_message_bytes: int = 16 << 20,
                 channel_options: Sequence[Tuple[str, Any]] = ()) -> None:
        self.target = target
        self.timeout = timeout
        self.enroll_timeout = enroll_timeout
        options = [("grpc.max_send_message_length", max_message_bytes),
                   ("grpc.max_receive_message_length", max_message_bytes)]
        if server_name:
            options.append(("grpc.ssl_target_name_override", server_name))
        options.extend(channel_options)

        def pem(value):
            if value is None or isinstance(value, bytes):
                return value
            return _read(value)

        use_tls = tls if tls is not None else (tls_ca is not None or tls_cert is not None)
        if use_tls:
            creds = grpc.ssl_channel_credentials(root_certificates=pem(tls_ca),
                                                 private_key=pem(tls_key),
                                                 certificate_chain=pem(tls_cert))
            channel = grpc.secure_channel(target, creds, options=options)
        else:
            channel = grpc.insecure_channel(target, options=options)
        self._raw_channel = channel
        if token:
            channel = grpc.intercept_channel(channel, _BearerInterceptor(token.strip()))
        self.channel: grpc.Channel = channel
        """The channel (with the token interceptor): build other stubs on it."""
        self._ar = ar_grpc.ActiveRecognitionStub(channel)
        self._perception = perception_pb2_grpc.PerceptionStub(channel)
        self._people = people_pb2_grpc.PeopleStub(channel)
        self._classroom = classroom_pb2_grpc.ClassroomStub(channel)
        self._analytics = analytics_pb2_grpc.AnalyticsStub(channel)

    # ---- plumbing
    def _unary(self, method, request, name: str, metadata=(), timeout: Optional[float] = None):
        try:
            return method(request, timeout=self.timeout if timeout is None else timeout,
                          metadata=metadata)
        except grpc.RpcError as e:
            raise errors.from_rpc_error(e, name) from None

    def _unary_with_call(self, method, request, name: str, metadata=()):
        try:
            return method.with_call(request, timeout=self.timeout, metadata=metadata)
        except grpc.RpcError as e:
            raise errors.from_rpc_error(e, name) from None

    def close(self) -> None:
        """Closes the channel (open streams end)."""
        self._raw_channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def wait_ready(self, timeout: float = 10.0) -> None:
        """Waits until the channel is connected; UnavailableError if it is not within `timeout`."""
        try:
            grpc.channel_ready_future(self._raw_channel).result(timeout=timeout)
        except grpc.FutureTimeoutError:
            raise errors.UnavailableError("rubid at %s not reachable within %s s"
                                          % (self.target, timeout)) from None

    # ---- active recognition
    def models(self, model: str = "") -> List[Dict[str, Any]]:
        """The object models rubid serves (GetModelInfo), as dicts."""
        r = self._unary(self._ar.GetModelInfo, ar_pb2.GetModelInfoRequest(model=model),
                        "rubi.v1.ActiveRecognition/GetModelInfo")
        return [_to_dict(m) for m in r.models]

    def episode(self, model: str, arm: Union[str, int] = "right", *, policy: str = "",
                belief_update: Optional[str] = None, max_steps: int = 0,
                confidence_stop: float = 0.0, seed: Optional[int] = None,
                non_repeated_visits: Optional[bool] = None,
                initial_wrist_angle: Optional[float] = None) -> Episode:
        """An inspection episode of a held object; use it as a context manager.

        model: an object model rubid serves (models()); arm: "left" or "right";
        policy: "random", "sequential", "infogain", a learned one, or "" for
        the model's default; belief_update: None, "naive_bayes" or "dirichlet";
        max_steps: observations before done (0: rubid's default);
        confidence_stop: stop once the top posterior reaches it (0: off);
        seed: the policy's seed; initial_wrist_angle: the wrist now (lets the
        policy choose first_action before any observation).
        """
        req = ar_pb2.StartEpisodeRequest(
            arm=_choice(_ARMS, arm, "arm"), model=model, policy=policy,
            belief_update=_choice(_BELIEF_UPDATES, belief_update, "belief_update"),
            max_steps=max_steps, confidence_stop=confidence_stop)
        if seed is not None:
            req.seed = seed
        if non_repeated_visits is not None:
            req.non_repeated_visits = non_repeated_visits
        if initial_wrist_angle is not None:
            req.initial_wrist_angle = initial_wrist_angle
        return Episode(self, req)

    # ---- perception
    def analyze(self, frame: Any, *, classroom: str, robot: str = "", camera: str = "",
                activity_id: str = "", capture_time: Optional[float] = None,
                sequence: int = 0) -> Dict[str, Any]:
        """One frame (AnalyzeFrame): its FrameAnalysis as a dict (faces, boxes, identities)."""
        f = perception_pb2.Frame(image=to_image(frame), classroom_id=classroom, robot_id=robot,
                                 camera_id=camera, activity_id=activity_id, sequence=sequence)
        if capture_time is None:
            f.capture_time.GetCurrentTime()
        else:
            f.capture_time.FromNanoseconds(int(round(capture_time * 1e9)))
        return _to_dict(self._unary(self._perception.AnalyzeFrame, f,
                                    "rubi.v1.Perception/AnalyzeFrame",
                                    timeout=max(self.timeout, self.enroll_timeout)))

    def frames(self, classroom: str, robot: str, camera: str, *, activity_id: str = "",
               queue_size: int = 2, policy: str = BLOCK, server_drop_policy: Optional[str] = None,
               send_timeout: Optional[float] = None, stream_timeout: Optional[float] = None,
               color: str = "bgr", encode: Optional[str] = "auto",
               jpeg_quality: int = 85) -> FrameStream:
        """A frame stream of one camera (StreamFrames) with backpressure; a context manager.

        queue_size: frames waiting on this side at most; policy: what send()
        does when they are that many - "block" (wait; the default, and rubid
        then analyses every frame: server_drop_policy "wait"), "drop_oldest"
        or "drop_newest" (a live camera: rubid drops too, server_drop_policy
        "drop_oldest"). send_timeout bounds a blocking send (then the frame is
        dropped). stream_timeout: the whole call's deadline (None: none).
        color/encode/jpeg_quality: how image arrays are sent (frames.to_image).
        """
        return FrameStream(self._perception, classroom=classroom, robot=robot, camera=camera,
                           activity_id=activity_id, queue_size=queue_size, policy=policy,
                           server_drop_policy=server_drop_policy, send_timeout=send_timeout,
                           timeout=stream_timeout, color=color, encode=encode,
                           jpeg_quality=jpeg_quality)

    # ---- people
    def enroll(self, classroom: str, name: str, images: Iterable[Any], *, role: str = "toddler",
               face_crops: bool = False) -> Person:
        """Enrols a person from images (bytes, paths or arrays), each showing one face."""
        req = people_pb2.EnrollPersonRequest(classroom_id=classroom, name=name,
                                             role=_choice(_ROLES, role, "role"))
        for image in images:
            req.images.add(image=to_image(image), is_face_crop=face_crops)
        return Person.from_pb(self._unary(self._people.EnrollPerson, req,
                                          "rubi.v1.People/EnrollPerson",
                                          timeout=self.enroll_timeout))

    def enroll_folder(self, classroom: str, name: str, folder: PathLike, *,
                      role: str = "toddler", face_crops: bool = False) -> Person:
        """Enrols `name` from every .jpg/.jpeg/.png in `folder` (sorted by file name).

        Each photo must show exactly one face (face_crops=True: the photos
        are tight face crops, detection is skipped). rubid stores nothing
        when one is refused; the error's note names the file behind rubid's
        image index. Raises AlreadyExistsError when the name is taken, and
        ValueError for a folder without photos.
        """
        files = sorted(os.path.join(folder, n) for n in os.listdir(folder)
                       if n.lower().endswith(IMAGE_SUFFIXES)
                       and os.path.isfile(os.path.join(folder, n)))
        if not files:
            raise ValueError("no %s photos in %s" % ("/".join(IMAGE_SUFFIXES), folder))
        try:
            return self.enroll(classroom, name, [_read(f) for f in files], role=role,
                               face_crops=face_crops)
        except errors.InvalidArgumentError as e:
            e.note = "images in order: " + ", ".join(
                "%d=%s" % (i, os.path.basename(f)) for i, f in enumerate(files))
            raise

    def enroll_folders(self, classroom: str, root: PathLike, *, role: str = "toddler",
                       face_crops: bool = False) -> Dict[str, Person]:
        """Enrols one person per sub-folder of `root` (the folder's name is the person's name).

        Names already enrolled in the classroom are skipped (not in the result).
        """
        existing = {p.name for p in self.people(classroom)}
        out = {}
        for name in sorted(os.listdir(root)):
            path = os.path.join(root, name)
            if os.path.isdir(path) and name not in existing:
                out[name] = self.enroll_folder(classroom, name, path, role=role,
                                               face_crops=face_crops)
        return out

    def people(self, classroom: str = "") -> List[Person]:
        """The enrolled people of a classroom ("" : every classroom)."""
        r = self._unary(self._people.ListPeople, people_pb2.ListPeopleRequest(
            classroom_id=classroom), "rubi.v1.People/ListPeople")
        return [Person.from_pb(p) for p in r.people]

    def delete_person(self, person_id: str) -> Dict[str, Any]:
        """Deletes a person, their features and every sighting of them."""
        return _to_dict(self._unary(self._people.DeletePerson, people_pb2.DeletePersonRequest(
            person_id=person_id), "rubi.v1.People/DeletePerson"))

    # ---- activities
    def start_activity(self, classroom: str, robot: str, name: str, kind: str = "song", *,
                       start_time: Optional[float] = None) -> str:
        """StartActivity: returns the activity id. kind: song, game, give_and_take or idle."""
        req = classroom_pb2.StartActivityRequest(classroom_id=classroom, robot_id=robot,
                                                 name=name, kind=_choice(_KINDS, kind, "kind"))
        _set_time(req.start_time, start_time)
        return self._unary(self._classroom.StartActivity, req,
                           "rubi.v1.Classroom/StartActivity").activity_id

    def end_activity(self, activity_id: str, *, end_time: Optional[float] = None) -> Dict[str, Any]:
        """EndActivity: the ended activity as a dict."""
        req = classroom_pb2.EndActivityRequest(activity_id=activity_id)
        _set_time(req.end_time, end_time)
        return _to_dict(self._unary(self._classroom.EndActivity, req,
                                    "rubi.v1.Classroom/EndActivity").activity)

    def activity(self, classroom: str, robot: str, name: str, kind: str = "song") -> "_Activity":
        """Context manager: StartActivity on enter, EndActivity on exit; `as` gives the id."""
        return _Activity(self, classroom, robot, name, kind)

    def activities(self, classroom: str, *, name: str = "", start: Optional[float] = None,
                   end: Optional[float] = None) -> List[Dict[str, Any]]:
        """ListActivities, as dicts."""
        req = classroom_pb2.ListActivitiesRequest(classroom_id=classroom, name=name)
        _set_range(req, start, end)
        r = self._unary(self._classroom.ListActivities, req, "rubi.v1.Classroom/ListActivities")
        return [_to_dict(a) for a in r.activities]

    # ---- analytics (dicts, field names as in analytics.proto)
    def rubigram(self, classroom: str, *, start: Optional[float] = None,
                 end: Optional[float] = None, weighting: str = "intervals",
                 min_support: int = 0) -> Dict[str, Any]:
        """GetRubiGram: nodes (who was seen with rubi) and edges (who with whom)."""
        req = analytics_pb2.GetRubiGramRequest(
            classroom_id=classroom, weighting=_choice(_WEIGHTINGS, weighting, "weighting"),
            min_support=min_support)
        _set_range(req, start, end)
        return _to_dict(self._unary(self._analytics.GetRubiGram, req,
                                    "rubi.v1.Analytics/GetRubiGram"))

    def preferences(self, classroom: str, *, start: Optional[float] = None,
                    end: Optional[float] = None, channel: str = "joy",
                    threshold: float = 0.0) -> Dict[str, Any]:
        """GetActivityPreferences: activities ranked by the channel (joy by default)."""
        req = analytics_pb2.GetActivityPreferencesRequest(
            classroom_id=classroom, channel=_choice(_CHANNELS, channel, "channel"),
            threshold=threshold)
        _set_range(req, start, end)
        return _to_dict(self._unary(self._analytics.GetActivityPreferences, req,
                                    "rubi.v1.Analytics/GetActivityPreferences"))

    def timeline(self, classroom: str, activity_name: str, *, start: Optional[float] = None,
                 end: Optional[float] = None, channel: str = "joy",
                 bin_width_seconds: float = 10.0) -> Dict[str, Any]:
        """GetExpressionTimeline: the channel's mean over the course of an activity's trials."""
        req = analytics_pb2.GetExpressionTimelineRequest(
            classroom_id=classroom, activity_name=activity_name,
            channel=_choice(_CHANNELS, channel, "channel"), bin_width_seconds=bin_width_seconds)
        _set_range(req, start, end)
        return _to_dict(self._unary(self._analytics.GetExpressionTimeline, req,
                                    "rubi.v1.Analytics/GetExpressionTimeline"))


class _Activity:
    def __init__(self, client: Client, classroom: str, robot: str, name: str, kind: str) -> None:
        self._args = (client, classroom, robot, name, kind)
        self.activity_id = ""

    def __enter__(self) -> str:
        client, classroom, robot, name, kind = self._args
        self.activity_id = client.start_activity(classroom, robot, name, kind)
        return self.activity_id

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self._args[0].end_activity(self.activity_id)
        except errors.RubiError:
            if exc_type is None:
                raise


def _set_time(ts, when: Optional[float]) -> None:
    if when is None:
        ts.GetCurrentTime()
    else:
        ts.FromNanoseconds(int(round(when * 1e9)))


def _set_range(req, start: Optional[float], end: Optional[float]) -> None:
    if start is not None:
        req.range.start_time.FromNanoseconds(int(round(start * 1e9)))
    if end is not None:
        req.range.end_time.FromNanoseconds(int(round(end * 1e9)))
