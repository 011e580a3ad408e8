"""The study API's requests and responses (pydantic models).

Mesh names never appear here: candidates are the opaque public ids of :mod:`.stimuli`.
"""
from __future__ import annotations

from typing import Annotated, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field

AGE_BANDS = ("under 18", "18-24", "25-34", "35-44", "45-54", "55-64", "65 or over")
GENDERS = ("man", "woman", "others")  # as in the published result file names
MeshId = Annotated[str, Field(min_length=1, max_length=200)]
FieldValue = Annotated[str, Field(max_length=1000)]
# the platform's URL fields as the page read them (and, for the generic platform, "secret")
PlatformFields = dict[str, FieldValue]


class SubjectIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    age_band: Optional[Literal[AGE_BANDS]] = None  # type: ignore[valid-type]
    gender: Optional[Literal[GENDERS]] = None  # type: ignore[valid-type]
    consent: Optional[bool] = None           # required (true) when the study has a consent text
    participant: Optional[PlatformFields] = None


class JudgmentIn(BaseModel):
    """One answer. ``position``: the session's ``judged`` count when the pair was shown; with it
    an answer sent again (its acknowledgment was lost) is recognised and stored once."""
    model_config = ConfigDict(extra="forbid")
    session: int = Field(ge=1, le=2**62)
    round: int = Field(ge=1, le=1000)
    pair: tuple[MeshId, MeshId]
    winner: MeshId
    response_ms: Optional[float] = Field(default=None, ge=0, le=86_400_000)  # as the page measured
    position: Optional[int] = Field(default=None, ge=0, le=100_000)


class SessionOut(BaseModel):
    id: int
    object: str
    render: str
    round: int
    rounds: int
    judged: int
    total: int
    stimuli: list[str]          # every candidate id of the session, in no meaningful order
    left: str
    right: str


class CompletionOut(BaseModel):
    code: Optional[str]
    url: Optional[str]


class StateOut(BaseModel):
    subject: int
    render: str
    objects_total: int
    objects_done: int
    next_object: Optional[str]
    session: Optional[SessionOut]
    completion: Optional[CompletionOut]


class SubjectOut(StateOut):
    token: str
    resumed: bool
    resume_secret: Optional[str] = None   # generic platform: what the page keeps to come back


class RecruitmentOut(BaseModel):
    platform: str
    fields: list[str]


class ConfigOut(BaseModel):
    render: str
    objects: list[str]
    rounds: int
    design: str
    age_bands: list[str]
    genders: list[str]
    objects_per_subject: int
    consent: Optional[str]          # the text as written
    consent_html: Optional[str]     # as the page shows it (Markdown rendered, HTML disabled)
    recruitment: Optional[RecruitmentOut]
    resume_secret: bool             # the page keeps the secret given at start, to come back
    attention_checks: bool          # catch pairs are shown (the instructions say so)
    min_screen_width: int


class SubjectCounts(BaseModel):
    started: int
    finished: int


class ObjectProgress(BaseModel):
    object: str
    complete: int
    active: int                 # unfinished, answered within the last ``abandon_after_minutes``
    abandoned: int              # unfinished, idle longer
    target: Optional[int]


class CatchCounts(BaseModel):
    shown: int
    failed: int
    sessions_with_a_failure: int


class JudgmentCounts(BaseModel):
    total: int
    last_minute: int
    median_response_ms: Optional[float]   # server-measured, as screening reads them
    median_over: int


class ProgressOut(BaseModel):
    subjects: SubjectCounts
    objects_per_subject: int
    target_sessions: Optional[int]
    abandon_after_minutes: float
    objects: list[ObjectProgress]
    catch_trials: CatchCounts
    judgments: JudgmentCounts
    recruitment: Optional[str]
    catch_rate: float
    time: str


class ParticipantOut(BaseModel):
    subject_id: int
    platform: str
    fields: dict[str, str]      # the raw platform IDs, for paying people (never exported)
    created: str
    label: Optional[str]
    completion_code: Optional[str]
    objects_done: int
    finished: bool


class ParticipantsOut(BaseModel):
    participants: list[ParticipantOut]


class SessionsOut(BaseModel):
    sessions: list[dict]        # JudgmentStore.sessions()
