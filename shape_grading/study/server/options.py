"""How one study runs: the options of ``shape-grading study serve``, checked once, in one place.

The checks that need the dataset (the objects exist, each has meshes to compare and the catch
kinds at level 4) are made by the service that opens it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ...errors import ShapeGradingError
from .. import designs
from ..store import RENDERS
from . import recruitment

ROUNDS = 6
# catch pairs: the reference against a level-4 mesh of one of these kinds (plainly different)
CATCH_KINDS = ("unproportionalScaling", "poissonReconNoise", "smoothness")
MAX_NEW_SUBJECTS_PER_MINUTE = 10   # per address, for new subjects and for resumes alike
ABANDON_AFTER_MINUTES = 60.0
MIN_SCREEN_WIDTH = 1000            # CSS pixels: two candidates side by side, the reference below
CONSENT_FORMATS = ("markdown", "text")


@dataclass(frozen=True)
class StudyOptions:
    """One study's options; a bad value raises ShapeGradingError naming the option.

    ``objects``: the objects graded (default every object of the dataset); ``render``: the
    render style; ``design``: the pair design (:mod:`..designs`); ``recruitment``: the platform
    participants arrive from (:mod:`.recruitment`), None for a subject per browser;
    ``consent``: the consent text, Markdown (HTML disabled) or plain text per
    ``consent_format``; ``completion_code``: one code for everyone (default one per subject);
    ``completion_url``: the link back shown with it (``{code}`` replaced); ``catch_rate``: the
    chance of a catch pair before each judgment; ``objects_per_subject``: sessions per subject
    (default every object); ``target_sessions``: complete sessions wanted per object (shown to
    the operator); ``seed``: derive session seeds from it (simulations, tests; default random);
    ``max_subjects``: subjects the study takes in all; ``max_new_subjects_per_minute``: new
    subjects, and resumes, per minute and address (0: no limit); ``abandon_after``: minutes
    without an answer after which an unfinished session counts as abandoned;
    ``min_screen_width``: the narrowest window (CSS pixels) the page runs in.
    """

    objects: tuple[str, ...] | None = None
    render: str = "diffuse"
    design: str = designs.DEFAULT
    recruitment: str | None = None
    consent: str | None = None
    consent_format: str = "markdown"
    completion_code: str | None = None
    completion_url: str | None = None
    catch_rate: float = 0.0
    catch_kinds: tuple[str, ...] = CATCH_KINDS
    objects_per_subject: int | None = None
    target_sessions: int | None = None
    seed: int | None = None
    max_subjects: int | None = None
    max_new_subjects_per_minute: int = MAX_NEW_SUBJECTS_PER_MINUTE
    abandon_after: float = ABANDON_AFTER_MINUTES
    min_screen_width: int = MIN_SCREEN_WIDTH

    def __post_init__(self):
        if self.objects is not None:
            object.__setattr__(self, "objects", tuple(self.objects) or None)
        designs.get(self.design)  # an unknown design is refused at start-up
        if self.render not in RENDERS:
            raise ShapeGradingError(f"render must be one of {', '.join(RENDERS)}, "
                                    f"got {self.render!r}")
        if self.recruitment is not None and self.recruitment not in recruitment.PLATFORMS:
            raise ShapeGradingError(f"--recruitment must be one of "
                                    f"{', '.join(recruitment.PLATFORMS)}, got {self.recruitment!r}")
        if self.consent_format not in CONSENT_FORMATS:
            raise ShapeGradingError(f"consent format must be one of {', '.join(CONSENT_FORMATS)},"
                                    f" got {self.consent_format!r}")
        if not (math.isfinite(self.catch_rate) and 0 <= self.catch_rate < 1):
            raise ShapeGradingError(f"--catch-rate must be in [0, 1), got {self.catch_rate}")
        for name in ("objects_per_subject", "target_sessions", "max_subjects"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ShapeGradingError(f"--{name.replace('_', '-')} must be at least 1, "
                                        f"got {value}")
        if self.max_new_subjects_per_minute < 0:
            raise ShapeGradingError("--max-new-subjects-per-minute must be 0 (no limit) or more,"
                                    f" got {self.max_new_subjects_per_minute}")
        if not (math.isfinite(self.abandon_after) and self.abandon_after > 0):
            raise ShapeGradingError(f"--abandon-after must be a positive number of minutes, "
                                    f"got {self.abandon_after}")
        if self.min_screen_width < 0:
            raise ShapeGradingError(f"--min-screen-width must be 0 or more pixels, "
                                    f"got {self.min_screen_width}")
        if self.completion_code is not None:
            recruitment.check_completion_code(self.completion_code)
        if self.completion_url:
            recruitment.check_completion_url(self.completion_url)

    def warnings(self) -> list[str]:
        """What an operator should hear before the first participant arrives."""
        out = []
        if self.recruitment == "prolific" and self.completion_code is None:
            out.append("--recruitment prolific without --completion-code: every participant "
                       "gets a code of their own, which Prolific's check of the study's "
                       "completion code flags; give the code of your Prolific study with "
                       "--completion-code")
        return out
