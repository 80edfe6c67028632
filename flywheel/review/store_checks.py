"""The consistency checks on stored samples, against the store's canonical samples.

The reference (a checker fitted on the canonical training samples, with their stored photo
embeddings) is fitted by ``scanhd worker`` whenever the canonical samples changed and stored in
the database (:meth:`StoreChecker.update_reference`); the web workers load the newest one
(:meth:`StoreChecker.sync`) and never fit. Until the first is stored (or while the store has
fewer than two canonical keys) a sample gets the checks that need no reference, ``instruction``
and ``physical``, and the others are reported as skipped with that reason.

A reference is stored pickled: it is the checker's own state (memories, recogniser, the
reference's embeddings), written only by the worker into the service's own database, which a
deployment already trusts with its models and keys; a checksum catches damaged bytes.
"""

from __future__ import annotations

import logging
import pickle
import threading
from collections.abc import Sequence
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from flywheel.checks import CheckerConfig, ConsistencyChecker, Criterion, Embeddings, Triplet
from flywheel.checks.instruction import check_instruction
from flywheel.checks.parser import parse_instruction
from flywheel.checks.physical import check_physical
from flywheel.checks.results import CheckResult
from flywheel.store import check_references
from flywheel.store.database import transaction
from flywheel.store.embeddings import image_embeddings, text_embeddings
from flywheel.store.models import Sample
from flywheel.store.photos import PhotoStore
from flywheel.store.samples import canonical_training
from scanhd.allocator import release_free_memory
from scanhd.arrays import FloatArray
from scanhd.encoders.base import Encoder
from scanhd.encoders.threads import background
from scanhd.profile import SensorProfile

logger = logging.getLogger("scanhd.checks")

NO_REFERENCE = "no fitted reference of canonical samples yet"


class StoreChecker:
    """``check_sample(session, sample)`` for verdicts and feedback; ``check_batch`` for imports."""

    def __init__(
        self,
        sessions: sessionmaker[Session],
        encoder: Encoder,
        profile: SensorProfile,
        photos: PhotoStore,
        config: CheckerConfig | None = None,
    ) -> None:
        self._sessions = sessions
        self._encoder = encoder
        self._profile = profile
        self._photos = photos
        self._config = config or CheckerConfig()
        self._checker: ConsistencyChecker | None = None
        self._reference_id: int | None = None
        self._texts: dict[str, FloatArray] = {}
        """Instruction embeddings of earlier fits (used by the fitting thread only)."""
        self._checked_texts: dict[str, FloatArray] = {}
        """Instruction embeddings for checks: the reference's, and those encoded since."""
        self._checked_texts_lock = threading.Lock()

    @property
    def fitted(self) -> bool:
        return self._checker is not None

    @property
    def reference_id(self) -> int | None:
        """The stored reference in use, if any."""
        return self._reference_id

    def sync(self) -> None:
        """Use the newest stored reference when it is not the one in use (a quick query when
        nothing changed)."""
        with self._sessions() as session:
            newest = check_references.newest(session)
            if newest is None or newest.id == self._reference_id:
                return
            data = check_references.read(session, newest.id)
        if data is None:
            return  # replaced or damaged meanwhile; the next sync takes the newer one
        checker = pickle.loads(data)  # written by the worker; see the module docstring
        if not isinstance(checker, ConsistencyChecker):
            logger.error("stored consistency reference %d is not a checker, ignored", newest.id)
            return
        self._use(checker, newest.id)
        del data, checker  # the old reference is gone with the swap; its pages go back now
        release_free_memory()
        logger.info("consistency reference %d in use (%d samples)", newest.id, newest.samples)

    def update_reference(self) -> bool:
        """Fit and store a reference on the current canonical samples when they changed since
        the newest stored one, else use that one; whether a fit ran. The fit yields the encoders
        to other threads (a retrain in the same process)."""
        with background(), self._sessions() as session, session.begin():
            through_event = check_references.last_status_event(session)
            stored = check_references.newest(session)
            if stored is not None and stored.through_event >= through_event:
                fresh = False
            else:
                fresh = True
                rows = canonical_training(session)
                images = image_embeddings(session, rows, self._encoder, self._photos)
        if not fresh:
            self.sync()
            return False
        if len({row.key or row.id for row in rows}) < 2:
            return False
        with background():
            texts = text_embeddings(self._encoder, [row.instruction for row in rows], self._texts)
            checker = ConsistencyChecker(self._profile, self._config).fit(
                [triplet_of(row) for row in rows], Embeddings(images, texts)
            )
            checker.fit_whole()
        data = pickle.dumps(checker, protocol=pickle.HIGHEST_PROTOCOL)
        with transaction(self._sessions) as session:
            row = check_references.add(session, data, len(rows), through_event)
        self._use(checker, row.id)
        logger.info(
            "consistency reference %d fitted on %d canonical samples (%.1f MB)",
            row.id,
            len(rows),
            len(data) / 1e6,
        )
        return True

    def _use(self, checker: ConsistencyChecker, reference_id: int) -> None:
        with self._checked_texts_lock:
            self._checked_texts = checker.reference_texts()
        self._checker, self._reference_id = checker, reference_id

    def check_sample(self, session: Session, sample: Sample) -> list[dict[str, Any]]:
        """Every criterion's result on one stored sample, as JSON."""
        triplet = triplet_of(sample)
        checker = self._checker
        if checker is None:
            return [result.to_json() for result in self._without_reference(triplet)]
        # Under the lock, as checks run in request threads: a known instruction is a lookup, a
        # new one is encoded once (the encoder would take one thread at a time anyway).
        with self._checked_texts_lock:
            texts = text_embeddings(self._encoder, [sample.instruction], self._checked_texts)
        embeddings = Embeddings(
            image_embeddings(session, [sample], self._encoder, self._photos), texts
        )
        [report] = checker.check([triplet], embeddings)
        return [result.to_json() for result in report.results]

    def check_batch(
        self, samples: Sequence[Sample], images: FloatArray
    ) -> list[list[dict[str, Any]]]:
        """Check a batch against itself (k-fold by key), as ``scanhd check`` checks a dataset."""
        triplets = [triplet_of(sample) for sample in samples]
        embeddings = Embeddings(
            images, text_embeddings(self._encoder, [sample.instruction for sample in samples])
        )
        checker = ConsistencyChecker(self._profile, self._config).fit(triplets, embeddings)
        return [
            [result.to_json() for result in report.results]
            for report in checker.check(triplets, embeddings)
        ]

    def _without_reference(self, triplet: Triplet) -> list[CheckResult]:
        results = {
            Criterion.INSTRUCTION: check_instruction(
                parse_instruction(triplet.instruction), triplet.slots
            ),
            Criterion.PHYSICAL: check_physical(self._profile, triplet.parameters),
        }
        return [
            results.get(name) or CheckResult.skip(name, "no reference", NO_REFERENCE)
            for name in Criterion
        ]


def triplet_of(sample: Sample) -> Triplet:
    return Triplet(
        id=sample.id,
        instruction=sample.instruction,
        parameters=sample.parameters,
        slots=sample.slots,
        key=sample.key,
        object=sample.object_id,
    )
