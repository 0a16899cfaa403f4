"""Plain dataclasses returned by rubi_client (no protobuf types leak out)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional, Tuple

from .errors import RubiError

_DONE_REASONS = {0: "", 1: "budget", 2: "confident", 3: "exhausted"}
_ROLES = {0: "", 1: "toddler", 2: "adult", 3: "teacher"}


@dataclass(frozen=True)
class Action:
    """Where to turn the wrist next."""

    index: int
    """Index into the model's action set."""
    offset: float
    """Rotation from the current wrist angle, radians."""
    target_angle: float
    """The resulting wrist angle (clamped into the arm's range), radians."""

    @classmethod
    def from_pb(cls, a) -> "Action":
        return cls(index=a.index, offset=a.offset, target_angle=a.target_angle)


@dataclass(frozen=True)
class LabelProbability:
    label_index: int
    label: str
    probability: float


@dataclass(frozen=True)
class Observation:
    """rubid's answer to one observation: the updated belief and the next action."""

    step: int
    """Observations applied so far (1 after the first)."""
    predicted_label: str
    predicted_label_index: int
    confidence: float
    top: List[LabelProbability]
    next_action: Optional[Action]
    """None once the episode is done."""
    done: bool
    done_reason: str
    """"" while running, else "budget", "confident" or "exhausted"."""
    posterior: List[float] = field(default_factory=list)
    """The full posterior when observe(..., include_posterior=True)."""

    @classmethod
    def from_pb(cls, r) -> "Observation":
        return cls(
            step=r.step, predicted_label=r.predicted_label,
            predicted_label_index=r.predicted_label_index, confidence=r.confidence,
            top=[LabelProbability(t.label_index, t.label, t.probability) for t in r.top],
            next_action=Action.from_pb(r.next_action) if r.HasField("next_action") else None,
            done=r.done, done_reason=_DONE_REASONS.get(r.done_reason, str(r.done_reason)),
            posterior=list(r.posterior))


@dataclass(frozen=True)
class EpisodeSummary:
    """What EndEpisode reports about a finished episode."""

    steps: int
    visited_angles: List[float]
    actions: List[int]
    final_label: str
    final_label_index: int
    final_confidence: float
    done: bool
    done_reason: str
    duration_seconds: float

    @classmethod
    def from_pb(cls, s) -> "EpisodeSummary":
        return cls(steps=s.steps, visited_angles=list(s.visited_angles), actions=list(s.actions),
                   final_label=s.final_label, final_label_index=s.final_label_index,
                   final_confidence=s.final_confidence, done=s.done,
                   done_reason=_DONE_REASONS.get(s.done_reason, str(s.done_reason)),
                   duration_seconds=s.duration_seconds)


@dataclass(frozen=True)
class Face:
    """One face in an analysed frame."""

    box: Tuple[float, float, float, float]
    """(x, y, width, height) in pixels, (x, y) the top-left corner."""
    detection_score: float
    person_id: str
    """"" when the face is nobody enrolled."""
    known: bool
    identity_confidence: float
    expressions: dict
    """The seven channels (anger, disgust, fear, joy, sadness, surprise, neutral) -> [0, 1]."""
    landmarks: List[Tuple[float, float]]
    sighting_id: str

    @classmethod
    def from_pb(cls, f) -> "Face":
        e = f.expressions
        return cls(
            box=(f.box.x, f.box.y, f.box.width, f.box.height), detection_score=f.detection_score,
            person_id=f.identity.person_id, known=f.identity.known,
            identity_confidence=f.identity.confidence,
            expressions={"anger": e.anger, "disgust": e.disgust, "fear": e.fear, "joy": e.joy,
                         "sadness": e.sadness, "surprise": e.surprise, "neutral": e.neutral},
            landmarks=[(p.x, p.y) for p in f.landmarks], sighting_id=f.sighting_id)


@dataclass(frozen=True)
class FrameResult:
    """The analysis of one frame (or why it could not be analysed)."""

    sequence: int
    """The frame's sequence number (FrameStream.send returns it)."""
    camera_id: str
    width: int
    height: int
    faces: List[Face]
    dropped_before: int
    """Frames rubid dropped (server-side DROP_OLDEST) since the previous result."""
    total_ms: float
    error: Optional[RubiError] = None
    """Set (not raised) when rubid could not analyse this frame; the stream goes on."""

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class Person:
    person_id: str
    classroom_id: str
    name: str
    role: str
    num_images: int

    @classmethod
    def from_pb(cls, p) -> "Person":
        return cls(person_id=p.person_id, classroom_id=p.classroom_id, name=p.name,
                   role=_ROLES.get(p.role, str(p.role)), num_images=p.num_images)
