"""The consistency checks on stored samples, against the store's canonical samples.

The reference (the canonical training samples, with their stored photo embeddings) is fitted
in a background thread on first need and swapped in whole when ready, so a request never waits
for a fit;
until the first fit is ready (or while the store has fewer than two canonical keys) a sample
gets the checks that need no reference, ``instruction`` and ``physical``, and the others are
reported as skipped with that reason.
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
from collections.abc import Sequence
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from flywheel.checks import CheckerConfig, ConsistencyChecker, Criterion, Embeddings, Triplet
from flywheel.checks.instruction import check_instruction
from flywheel.checks.parser import parse_instruction
from flywheel.checks.physical import check_physical
from flywheel.checks.results import CheckResult
from flywheel.store.embeddings import image_embeddings, text_embeddings
from flywheel.store.models import Sample
from flywheel.store.photos import PhotoStore
from scanhd.encoders.base import Encoder, FloatArray
from scanhd.encoders.threads import background
from scanhd.profile import SensorProfile

logger = logging.getLogger("scanhd.checks")

NO_REFERENCE = "no fitted reference of canonical samples yet"
REFIT_NICENESS = 10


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
        self._refresh_lock = threading.Lock()
        self._texts: dict[str, FloatArray] = {}
        """Instruction embeddings of earlier refits (used under the refresh lock only)."""

    @property
    def fitted(self) -> bool:
        return self._checker is not None

    def refresh(self, *, wait: bool = False) -> None:
        """Refit the reference on the current canonical samples (in the background)."""
        thread = threading.Thread(target=self._refit, name="checks-refit", daemon=True)
        thread.start()
        if wait:
            thread.join()

    def check_sample(self, session: Session, sample: Sample) -> list[dict[str, Any]]:
        """Every criterion's result on one stored sample, as JSON."""
        triplet = triplet_of(sample)
        checker = self._checker
        if checker is None:
            if not self._refresh_lock.locked():
                self.refresh()  # fitted on first need, so idle workers spend nothing on it
            return [result.to_json() for result in self._without_reference(triplet)]
        embeddings = Embeddings(
            image_embeddings(session, [sample], self._encoder, self._photos),
            text_embeddings(self._encoder, [sample.instruction]),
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

    def _refit(self) -> None:
        with contextlib.suppress(OSError):
            # A background fit must not slow the requests and retrains of this worker.
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), REFIT_NICENESS)
        with self._refresh_lock, background():
            try:
                with self._sessions() as session, session.begin():
                    rows = list(
                        session.scalars(
                            select(Sample)
                            .where(Sample.status == "canonical", Sample.split == "train")
                            .order_by(Sample.id)
                        )
                    )
                    images = image_embeddings(session, rows, self._encoder, self._photos)
                if len({row.key or row.id for row in rows}) < 2:
                    return
                triplets = [triplet_of(row) for row in rows]
                texts = text_embeddings(
                    self._encoder, [row.instruction for row in rows], self._texts
                )
                embeddings = Embeddings(images, texts)
                self._checker = ConsistencyChecker(self._profile, self._config).fit(
                    triplets, embeddings
                )
                logger.info("consistency reference fitted on %d canonical samples", len(rows))
            except Exception:
                logger.exception("the consistency reference could not be fitted")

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
