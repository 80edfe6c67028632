"""The closed vocabularies of the store: every status, source, role and outcome a row can hold.

Each value is the string stored in the database and sent in JSON, so a member compares equal to
(and serialises as) its text, and rows written before these types existed read back unchanged.
"""

from __future__ import annotations

from enum import StrEnum


class SampleStatus(StrEnum):
    """Where a sample stands: ``candidate`` -> ``needs_review`` -> ``canonical`` or ``rejected``."""

    CANDIDATE = "candidate"
    NEEDS_REVIEW = "needs_review"
    CANONICAL = "canonical"
    REJECTED = "rejected"


class Provenance(StrEnum):
    """Where a sample came from: the synthetic world, an imported data directory, a cell's
    feedback, or a reviewer's revision."""

    WORLD = "world"
    IMPORT = "import"
    FEEDBACK = "feedback"
    REVIEW = "review"


class Split(StrEnum):
    """``holdout`` samples score candidate models and are never learned."""

    TRAIN = "train"
    HOLDOUT = "holdout"


class Role(StrEnum):
    """What an API key may do; an admin may do everything."""

    CELL = "cell"
    REVIEWER = "reviewer"
    ADMIN = "admin"


class Outcome(StrEnum):
    """How a scan came out, as the cell reports it in its feedback."""

    OK = "ok"
    SATURATED = "saturated"
    CLIPPED = "clipped"
    DROPOUTS = "dropouts"
    TOO_SPARSE = "too_sparse"
    OTHER = "other"


class ReviewSource(StrEnum):
    """Why an item is in the review queue: a failed check, a doubtful live answer, or feedback."""

    CHECK = "check"
    LIVE = "live"
    FEEDBACK = "feedback"


class ReviewStatus(StrEnum):
    """A review item is ``open`` until a reviewer claims it, and ``done`` once decided."""

    OPEN = "open"
    CLAIMED = "claimed"
    DONE = "done"


class Decision(StrEnum):
    """A reviewer's verdict on an item."""

    ACCEPT = "accept"
    REVISE = "revise"
    REJECT = "reject"


class FeedbackCriterion(StrEnum):
    """What a reviewer's note on a verdict is about."""

    INSTRUCTION = "instruction"
    APPEARANCE = "appearance"
    CROSS_VIEW = "cross_view"
    PHYSICAL = "physical"
    PARAMETERS = "parameters"
    OTHER = "other"


class Triage(StrEnum):
    """A flagged live answer waits ``pending`` until the live review budget queues it, finds it
    over ``budget``, or a ``duplicate`` of an answer already queued."""

    PENDING = "pending"
    QUEUED = "queued"
    BUDGET = "budget"
    DUPLICATE = "duplicate"


class RetrainKind(StrEnum):
    """An incremental retrain learns and unlearns the changed samples; a full one refits."""

    INCREMENTAL = "incremental"
    FULL = "full"


class RetrainStatus(StrEnum):
    """A job is ``queued`` until a worker takes it, then ``running``, then how it ended:
    ``abandoned`` when its worker died."""

    QUEUED = "queued"
    RUNNING = "running"
    PROMOTED = "promoted"
    REJECTED = "rejected"
    SKIPPED = "skipped"
    FAILED = "failed"
    ABANDONED = "abandoned"


PENDING_RETRAIN_STATUSES = (RetrainStatus.QUEUED, RetrainStatus.RUNNING)
"""The statuses of a job not yet ended, of which at most one exists."""


class ContributionAction(StrEnum):
    """Whether a sample was learned into a model version or unlearned from it."""

    LEARNED = "learned"
    UNLEARNED = "unlearned"
