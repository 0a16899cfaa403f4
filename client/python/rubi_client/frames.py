"""A camera's frames to rubid over one Perception.StreamFrames call, with backpressure."""
from __future__ import annotations

import collections
import os
import queue
import threading
import time
from typing import Any, Deque, Iterator, List, Optional

import grpc

from . import errors
from .types import Face, FrameResult
from .v1 import perception_pb2

#: send() waits while the queue is full (every frame is analysed; the robot slows down).
BLOCK = "block"
#: send() on a full queue throws the oldest waiting frame away (a live camera).
DROP_OLDEST = "drop_oldest"
#: send() on a full queue refuses the new frame (returns None).
DROP_NEWEST = "drop_newest"
POLICIES = (BLOCK, DROP_OLDEST, DROP_NEWEST)

_END = object()


def _try_import_cv2():
    try:
        import cv2  # type: ignore
        return cv2
    except ImportError:
        return None


def to_image(frame: Any, *, color: str = "bgr", encode: Optional[str] = "auto",
             jpeg_quality: int = 85) -> perception_pb2.Image:
    """Turns a frame into a rubi.v1.Image.

    frame: JPEG/PNG bytes (bytes, bytearray, memoryview), a path to such a
      file (str or os.PathLike), a perception_pb2.Image, or an 8-bit image
      array (numpy/OpenCV: shape (h, w) gray, (h, w, 3) or (h, w, 4)).
    color: channel order of 3/4-channel arrays, "bgr" (OpenCV's) or "rgb".
    encode: for arrays, "auto" JPEG-encodes with OpenCV when it is installed
      and sends raw pixels otherwise; "jpeg" needs OpenCV; None sends raw pixels.
    """
    if isinstance(frame, perception_pb2.Image):
        return frame
    if isinstance(frame, (bytes, bytearray, memoryview)):
        return perception_pb2.Image(encoded=bytes(frame))
    if isinstance(frame, (str, os.PathLike)):
        with open(frame, "rb") as f:
            return perception_pb2.Image(encoded=f.read())
    shape = getattr(frame, "shape", None)
    if shape is None or not hasattr(frame, "tobytes"):
        raise TypeError("a frame is JPEG/PNG bytes, a file path, a rubi Image or an image "
                        "array, not %s" % type(frame).__name__)
    if str(getattr(frame, "dtype", "uint8")) != "uint8":
        raise TypeError("image arrays must be uint8, not %s" % frame.dtype)
    if len(shape) == 3 and shape[2] == 1:
        shape = shape[:2]
    if len(shape) == 2:
        fmt = perception_pb2.PIXEL_FORMAT_GRAY8
    elif len(shape) == 3 and shape[2] in (3, 4):
        if color not in ("bgr", "rgb"):
            raise ValueError("color is 'bgr' or 'rgb', not %r" % color)
        fmt = {(3, "bgr"): perception_pb2.PIXEL_FORMAT_BGR8,
               (3, "rgb"): perception_pb2.PIXEL_FORMAT_RGB8,
               (4, "bgr"): perception_pb2.PIXEL_FORMAT_BGRA8,
               (4, "rgb"): perception_pb2.PIXEL_FORMAT_RGBA8}[(shape[2], color)]
    else:
        raise ValueError("image arrays are (h, w), (h, w, 3) or (h, w, 4), not %s" % (shape,))
    if encode in ("auto", "jpeg"):
        cv2 = _try_import_cv2()
        if cv2 is None and encode == "jpeg":
            raise RuntimeError("encode='jpeg' needs OpenCV (python3-opencv)")
        if cv2 is not None:
            img = frame
            if color == "rgb" and len(shape) == 3:
                img = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR if shape[2] == 3
                                   else cv2.COLOR_RGBA2BGRA)
            ok, buf = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), jpeg_quality])
            if not ok:
                raise ValueError("OpenCV could not JPEG-encode the frame")
            return perception_pb2.Image(encoded=buf.tobytes())
    elif encode is not None:
        raise ValueError("encode is 'auto', 'jpeg' or None, not %r" % encode)
    # tobytes() is C order (rows top to bottom, no padding) whatever the strides.
    return perception_pb2.Image(raw=perception_pb2.RawImage(
        width=int(shape[1]), height=int(shape[0]), format=fmt, pixels=frame.tobytes()))


def _timestamp(when: Optional[float], ts) -> None:
    if when is None:
        ts.GetCurrentTime()
    else:
        ts.FromNanoseconds(int(round(when * 1e9)))


class FrameStream:
    """Frames of one camera to rubid (Perception.StreamFrames), results back.

    Made by Client.frames(); use it as a context manager. send() puts a frame
    into a bounded queue that feeds the call; when the queue is full, the
    policy decides: BLOCK waits (with server-side WAIT, every frame is
    analysed and a slow rubid slows the robot down), DROP_OLDEST replaces the
    oldest waiting frame, DROP_NEWEST refuses the new one. Nothing is buffered
    without bound on the way out. Results (FrameResult, in order) are read by
    a background thread: iterate the stream (or results()) to wait for them,
    or call poll() in a robot loop to take what has arrived.

    Counters: sent (frames handed to gRPC), dropped (frames this client threw
    away), server_dropped (frames rubid dropped, the sum of dropped_before).
    Not meant to be shared by several sending threads.
    """

    def __init__(self, stub, *, classroom: str, robot: str, camera: str,
                 activity_id: str = "", queue_size: int = 2, policy: str = BLOCK,
                 server_drop_policy: Optional[str] = None, send_timeout: Optional[float] = None,
                 timeout: Optional[float] = None, metadata=(), color: str = "bgr",
                 encode: Optional[str] = "auto", jpeg_quality: int = 85) -> None:
        if policy not in POLICIES:
            raise ValueError("policy is one of %s, not %r" % (", ".join(POLICIES), policy))
        if queue_size < 1:
            raise ValueError("queue_size must be >= 1")
        if server_drop_policy is None:
            server_drop_policy = "wait" if policy == BLOCK else "drop_oldest"
        drop = {"wait": perception_pb2.DROP_POLICY_WAIT,
                "drop_oldest": perception_pb2.DROP_POLICY_DROP_OLDEST}.get(server_drop_policy)
        if drop is None:
            raise ValueError("server_drop_policy is 'wait' or 'drop_oldest', not %r"
                             % server_drop_policy)
        self.classroom, self.robot, self.camera = classroom, robot, camera
        self.activity_id = activity_id
        self.policy = policy
        self.send_timeout = send_timeout
        self._drop_policy = drop
        self._image_options = {"color": color, "encode": encode, "jpeg_quality": jpeg_quality}
        self._queue: "queue.Queue[Any]" = queue.Queue(maxsize=queue_size)
        self._lock = threading.Lock()
        self._results: Deque[Any] = collections.deque()
        self._arrived = threading.Condition(self._lock)
        self._sequence = 0
        self._first = True
        self._closed = False
        self._finished = False
        self._error: Optional[errors.RubiError] = None
        self.sent = 0
        self.dropped = 0
        self.server_dropped = 0
        self.received = 0
        self._call = stub.StreamFrames(self._requests(), timeout=timeout, metadata=metadata)
        self._reader = threading.Thread(target=self._read, name="rubi-frames-" + camera,
                                        daemon=True)
        self._reader.start()

    # ---- sending
    def _requests(self) -> Iterator[perception_pb2.Frame]:
        while True:
            item = self._queue.get()
            if item is _END:
                return
            if self._first:
                item.drop_policy = self._drop_policy
                self._first = False
            self.sent += 1
            yield item

    def send(self, frame: Any, *, capture_time: Optional[float] = None,
             sequence: Optional[int] = None, activity_id: Optional[str] = None) -> Optional[int]:
        """Queues a frame; returns its sequence number, or None when it was dropped.

        frame: see to_image() (JPEG bytes, a path, a numpy/OpenCV array, ...).
        capture_time: seconds since the epoch (time.time()); default now.
        sequence: the frame counter echoed in the result; default 1, 2, 3, ...
        Raises the stream's RubiError when the call has ended with an error,
        and RuntimeError after close().
        """
        if self._closed:
            raise RuntimeError("send() after close()")
        self._raise_if_failed()
        msg = perception_pb2.Frame(
            image=to_image(frame, **self._image_options), camera_id=self.camera,
            robot_id=self.robot, classroom_id=self.classroom,
            activity_id=self.activity_id if activity_id is None else activity_id)
        _timestamp(capture_time, msg.capture_time)
        self._sequence = self._sequence + 1 if sequence is None else sequence
        msg.sequence = self._sequence
        if self.policy == BLOCK:
            deadline = None if self.send_timeout is None else time.monotonic() + self.send_timeout
            while True:
                try:
                    self._queue.put(msg, timeout=0.05)
                    return msg.sequence
                except queue.Full:
                    self._raise_if_failed()
                    if self._finished:
                        raise errors.make_error(grpc.StatusCode.UNAVAILABLE,
                                                "the frame stream ended", "StreamFrames")
                    if deadline is not None and time.monotonic() >= deadline:
                        self.dropped += 1
                        return None
        try:
            self._queue.put_nowait(msg)
            return msg.sequence
        except queue.Full:
            pass
        self.dropped += 1
        if self.policy == DROP_NEWEST:
            return None
        try:  # DROP_OLDEST: make room (gRPC's thread may take one meanwhile: fine)
            self._queue.get_nowait()
        except queue.Empty:
            self.dropped -= 1
        try:
            self._queue.put_nowait(msg)
        except queue.Full:
            self.dropped += 1
            return None
        return msg.sequence

    @property
    def queued(self) -> int:
        """Frames waiting in this client's queue."""
        return self._queue.qsize()

    def close(self) -> None:
        """No more frames: rubid answers those already sent, then the stream ends."""
        if self._closed:
            return
        self._closed = True
        while True:
            try:
                self._queue.put(_END, timeout=0.05)
                return
            except queue.Full:
                if self._finished:
                    return

    def cancel(self) -> None:
        """Ends the call now; frames not yet answered are lost."""
        self._closed = True
        self._call.cancel()
        while True:  # unblock gRPC's request thread
            try:
                self._queue.put_nowait(_END)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                except queue.Empty:
                    pass

    # ---- receiving
    def _read(self) -> None:
        error = None
        try:
            for a in self._call:
                r = FrameResult(
                    sequence=a.sequence, camera_id=a.camera_id, width=a.width, height=a.height,
                    faces=[Face.from_pb(f) for f in a.faces], dropped_before=a.dropped_before,
                    total_ms=a.timings.total_ms,
                    error=(errors.from_code_number(a.error.code, a.error.message, "StreamFrames")
                           if a.HasField("error") and a.error.code != 0 else None))
                with self._lock:
                    self.server_dropped += a.dropped_before
                    self.received += 1
                    self._results.append(r)
                    self._arrived.notify_all()
        except grpc.RpcError as e:
            if e.code() != grpc.StatusCode.CANCELLED or not self._closed:
                error = errors.from_rpc_error(e, "rubi.v1.Perception/StreamFrames")
        finally:
            with self._lock:
                self._error = error
                self._finished = True
                self._arrived.notify_all()
            if not self._closed:  # unblock a sender waiting on the queue
                try:
                    self._queue.put_nowait(_END)
                except queue.Full:
                    pass

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise self._error

    def poll(self) -> List[FrameResult]:
        """The results that have arrived since the last poll (never waits)."""
        with self._lock:
            out = list(self._results)
            self._results.clear()
        return out

    def results(self, timeout: Optional[float] = None) -> Iterator[FrameResult]:
        """Yields results in order until the stream ends (after close()).

        Raises the stream's RubiError once the buffered results are out when
        the call failed; TimeoutError when `timeout` seconds pass without one.
        """
        while True:
            with self._lock:
                if not self._results and not self._finished:
                    self._arrived.wait_for(lambda: self._results or self._finished, timeout)
                if self._results:
                    r = self._results.popleft()
                elif self._finished:
                    self._raise_if_failed()
                    return
                else:
                    raise TimeoutError("no frame result within %s s" % timeout)
            yield r

    def __iter__(self) -> Iterator[FrameResult]:
        return self.results()

    def wait(self, timeout: Optional[float] = None) -> None:
        """After close(): waits until rubid has answered every frame and ended the call."""
        self._reader.join(timeout)
        if self._reader.is_alive():
            raise TimeoutError("the frame stream did not end within %s s" % timeout)
        self._raise_if_failed()

    @property
    def error(self) -> Optional[errors.RubiError]:
        """The error the call ended with, if it did."""
        return self._error

    def __enter__(self) -> "FrameStream":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.cancel()
            return
        self.close()
        self.wait()
