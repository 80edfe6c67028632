"""Retraining the memories into candidate model versions, promoted only if no worse.

Incremental: newly canonical samples are added with ``partial_fit`` (no full retrain) and
rejected samples that had been learned incrementally are unlearned with the weights recorded
when they were learned; a rejected sample learned inside a full fit has no such record and is
counted as ``needs_full_retrain`` (the service then runs a full retrain after it). Full: a
fresh fit on every canonical training sample. Either way the candidate is scored on the fixed
held-out samples beside its parent, and becomes active only if its average Exact is not lower
by more than ``tolerance_points`` plus the noise of the comparison (:func:`allowed_drop`);
otherwise it stays inactive with its report. The service queues a retrain (:func:`enqueue`, at most
one queued or running) and ``scanhd worker`` claims it. One retrain runs at a time across every
replica (a database lease kept alive by a heartbeat); a retrain whose process died stops renewing
it, the next claim takes the lease over, marks the dead one's job ``abandoned`` and runs a retry.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from datetime import timedelta
from typing import Any

import numpy as np
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import ConflictError, ModelUnavailableError
from flywheel.store import contributions, leases, retrain_jobs, samples, versions
from flywheel.store.database import transaction
from flywheel.store.embeddings import image_embeddings, relit_image_embeddings, text_embeddings
from flywheel.store.models import RetrainJob, Sample, utc_now
from flywheel.store.notifications import RETRAIN_CHANNEL, notify
from flywheel.store.photos import PhotoStore
from flywheel.store.vocabulary import ContributionAction, RetrainKind, RetrainStatus
from scanhd import artifact
from scanhd.arrays import BoolArray, Float64Array, FloatArray
from scanhd.encoders.base import Encoder
from scanhd.encoders.cache import EmbeddingCache
from scanhd.hyperparameters import Hyperparameters
from scanhd.intent.annotations import Annotations
from scanhd.profile import SensorProfile
from scanhd.recommender import ScanHDRecommender
from scanhd.training import annotate

logger = logging.getLogger("scanhd.retrain")

RETRAIN_LEASE = "retrain"
Shares = Float64Array
"""Per held-out sample, the percentage of its parameters answered right ``(n,)``."""
Right = BoolArray
"""Per held-out sample and parameter, whether the answer was right ``(n, P)``."""


@dataclass(frozen=True)
class RetrainPolicy:
    tolerance_points: float = 0.5
    """Drop of held-out average Exact (points) that promotes the candidate however precisely
    the held-out samples measure it."""
    noise_z: float = 1.645
    """Standard errors of the paired held-out differences that a drop may exceed the tolerance
    by: a held-out set of a few keys cannot tell a drop of two answers from noise, and a
    correction should not wait on it (1.645: one-sided 95%; 0: the tolerance alone)."""
    heartbeat: timedelta = timedelta(seconds=10)
    """How often a running retrain renews its lease."""
    takeover: timedelta = timedelta(seconds=60)
    """How long after its last heartbeat a retrain's lease may be taken over by another."""


@dataclass(frozen=True)
class Batch:
    """Stored samples with their embeddings and level indices."""

    ids: list[str]
    images: FloatArray
    texts: FloatArray
    targets: np.ndarray
    annotations: Annotations
    keys: list[str | None]
    photos: list[str]
    """Each sample's photo (its sha256 in the photo store)."""

    def __len__(self) -> int:
        return len(self.ids)


@dataclass(frozen=True)
class Started:
    """A retrain that holds the lease and has a job row."""

    job_id: str
    kind: RetrainKind
    holder: str
    heartbeat: leases.Heartbeat


class Retrainer:
    """Runs retrains against the store: one :func:`claim` took from the queue (what ``scanhd
    worker`` does), or one of its own now (:meth:`run`, ``scanhd retrain``).

    ``cache`` (of ``encoder``) keeps the relit photos' embeddings that a full retrain of a model
    with ``relit_views`` computes; stored photos' own embeddings are kept on their samples.
    """

    def __init__(
        self,
        sessions: sessionmaker[Session],
        encoder: Encoder,
        profile: SensorProfile,
        photos: PhotoStore,
        policy: RetrainPolicy | None = None,
        *,
        cache: EmbeddingCache,
    ) -> None:
        self._sessions = sessions
        self._encoder = encoder
        self._profile = profile
        self._photos = photos
        self._cache = cache
        self._policy = policy or RetrainPolicy()
        self._texts: dict[str, FloatArray] = {}
        # The held-out batch and the last candidate's answers on it: the next incremental
        # retrain starts from that candidate, so its gate scores only its own candidate.
        self._holdout: Batch | None = None
        self._scored: tuple[str, list[str], Right] | None = None

    def run(self, kind: RetrainKind, actor: str) -> RetrainJob:
        """Retrain now, in this thread; :class:`ConflictError` if another retrain is queued or
        running."""
        return self.execute(self.begin(kind, actor))

    def warm_up(self) -> str | None:
        """Do ahead what the first retrain of a process would do first: read and embed the
        held-out samples and score the active model on them (its gate's parent answers), so the
        first verdict after a start waits only for what a later one does; -> the version
        prepared, None without an active model."""
        with self._sessions() as session:
            version = versions.active_version(session)
            if version is None:
                return None
            data = versions.get_version(session, version, with_artifact=True).artifact
        parent = artifact.load(
            data, encoder_fingerprint=self._encoder.fingerprint(), profile=self._profile
        )
        holdout = self._holdout_batch()
        self._scored = (version, holdout.ids, self._right(parent.recommender, holdout))
        return version

    def begin(self, kind: RetrainKind, actor: str) -> Started:
        """Take the retrain lease and record a running job (quick; :meth:`execute` does the work).

        Raises :class:`ConflictError` if another retrain is queued or running on any replica. A
        job still ``running`` when the lease is taken is marked ``abandoned``: only the lease's
        holder runs a retrain, so its process died (or lost the lease) before recording an
        outcome.
        """
        holder = _take_lease(self._sessions, self._policy, actor)
        try:
            with transaction(self._sessions) as session:
                _abandon_running(session, holder)
                if retrain_jobs.has_queued(session):
                    raise ConflictError("a retrain is already queued")
                job = retrain_jobs.add_job(session, kind, actor, RetrainStatus.RUNNING)
        except BaseException:
            leases.release(self._sessions, RETRAIN_LEASE, holder)
            raise
        return _started(self._sessions, self._policy, job.id, kind, holder)

    def execute(self, started: Started) -> RetrainJob:
        """Run a begun retrain to the end, record its outcome and release the lease."""
        try:
            try:
                report, candidate, promoted = self._retrain(started)
                status = (
                    RetrainStatus.PROMOTED
                    if promoted
                    else (RetrainStatus.SKIPPED if candidate is None else RetrainStatus.REJECTED)
                )
            except Exception as exc:
                logger.exception("retrain failed")
                report, candidate, promoted, status = (
                    {"error": str(exc)},
                    None,
                    False,
                    RetrainStatus.FAILED,
                )
            with transaction(self._sessions) as session:
                job = retrain_jobs.lock_job(session, started.job_id)
                assert job is not None
                if job.status == RetrainStatus.RUNNING:  # not abandoned by a retrain that took over
                    job.status, job.report, job.promoted = status, report, promoted
                    # An incremental may have run full.
                    job.kind = RetrainKind(report.get("kind", job.kind))
                    job.parent_version = report.get("parent")
                    job.candidate_version, job.finished_at = candidate, utc_now()
        finally:
            started.heartbeat.stop()
            leases.release(self._sessions, RETRAIN_LEASE, started.holder)
        return job

    def _retrain(self, started: Started) -> tuple[dict[str, Any], str | None, bool]:
        """-> (report, candidate version, promoted)."""
        kind = started.kind
        with self._sessions() as session:
            parent_version = versions.active_version(session)
            if parent_version is None:
                raise ModelUnavailableError("no active model to retrain from")
            parent_bytes = versions.get_version(session, parent_version, with_artifact=True)
            parent_data = parent_bytes.artifact
            lineage = _lineage(session, parent_version)
            known = contributions.any_recorded(session, lineage)
        if kind == RetrainKind.INCREMENTAL and not known:
            # A version registered from outside the flywheel (trained elsewhere) says nothing
            # about which stored samples it learned, so adding to it would learn them twice.
            kind = RetrainKind.FULL
        parent = artifact.load(
            parent_data, encoder_fingerprint=self._encoder.fingerprint(), profile=self._profile
        )
        holdout = self._holdout_batch()
        if kind == RetrainKind.INCREMENTAL:
            candidate, changes, weights = self._incremental(parent_data, lineage)
        else:
            candidate, changes, weights = self._full(parent.recommender)
        if candidate is None:
            return {"parent": parent_version, "changes": changes, "skipped": True}, None, False
        right_before = self._right_of(parent_version, parent.recommender, holdout)
        right_after = self._right(candidate, holdout)
        before, after = _shares(right_before), _shares(right_after)
        allowed = allowed_drop(before, after, self._policy, holdout.keys)
        promoted = _percent(after) >= _percent(before) - allowed
        metrics = {
            "holdout": {
                "samples": len(holdout),
                "parent": _percent(before),
                "candidate": _percent(after),
                "allowed_drop": round(allowed, 3),
                "exact": {
                    "parent": self._exact_by_parameter(right_before),
                    "candidate": self._exact_by_parameter(right_after),
                },
            },
            "changes": changes,
            "kind": kind,
        }
        manifest = artifact.build_manifest(
            candidate,
            encoder_name=self._encoder.name,
            encoder_fingerprint=self._encoder.fingerprint(),
            image_dim=self._encoder.image_dim,
            text_dim=self._encoder.text_dim,
            data_hash=parent.manifest["training"]["data_hash"],
            samples=int(parent.manifest["training"]["samples"]) + changes["learned"],
            metrics={**parent.manifest.get("metrics", {}), "retrain": metrics},
            parent=parent_version,
        )
        version = str(manifest["version"])
        with transaction(self._sessions) as session:
            if not leases.holds(session, RETRAIN_LEASE, started.holder):
                # Another retrain took the lease over while this one could not renew it.
                raise ConflictError("the retrain lease was taken over; the candidate is dropped")
            note = f"{kind} retrain of {parent_version}: " + (
                f"held-out average Exact {_percent(before):.1f} -> {_percent(after):.1f}"
            )
            versions.add_version(session, artifact.to_bytes(candidate, manifest), manifest, note)
            contributions.record(session, version, weights)
            if promoted:
                versions.set_active(session, version, "retrain")
        self._scored = (version, holdout.ids, right_after)
        report = {"parent": parent_version, **metrics, "promoted": promoted, "version": version}
        return report, version, promoted

    def _incremental(
        self, parent_data: bytes, lineage: list[str]
    ) -> tuple[ScanHDRecommender | None, dict[str, int], list[contributions.Action]]:
        with self._sessions() as session:
            state = _learned_state(session, lineage)
        learned = {
            sid for sid, (action, _) in state.items() if action == ContributionAction.LEARNED
        }
        new = self._batch(lambda session: samples.canonical_training(session, exclude=learned))
        gone_ids = self._rejected(learned)
        removable = [sid for sid in gone_ids if state[sid][1] is not None]
        changes = {
            "learned": len(new),
            "unlearned": len(removable),
            "needs_full_retrain": len(gone_ids) - len(removable),
        }
        if not len(new) and not removable:
            return None, changes, []
        candidate = artifact.load(parent_data, profile=self._profile).recommender
        recorded: list[contributions.Action] = []
        if removable:
            gone = self._batch(lambda session: samples.samples_by_id(session, removable))
            order = [gone.ids.index(sid) for sid in removable]
            weights = np.asarray([state[sid][1] for sid in removable], dtype=np.float32)
            candidate.unlearn(gone.images[order], gone.texts[order], gone.targets[order], weights)
            recorded += [(sid, ContributionAction.UNLEARNED, None) for sid in removable]
        if len(new):
            candidate.partial_fit(new.images, new.texts, new.targets)
            recorded += [
                (sid, ContributionAction.LEARNED, [float(w) for w in row])
                for sid, row in zip(new.ids, candidate.update_weights_, strict=True)
            ]
        return candidate, changes, recorded

    def _full(
        self, parent: ScanHDRecommender
    ) -> tuple[ScanHDRecommender | None, dict[str, int], list[contributions.Action]]:
        data = self._batch(samples.canonical_training)
        if not len(data):
            return None, {"learned": 0, "unlearned": 0, "needs_full_retrain": 0}, []
        # The parent's hyperparameters, as an artifact rebuilds a recommender from them.
        candidate = ScanHDRecommender(self._profile, parent.hyperparameters)
        if candidate.hyperparameters.encoding == "slots" and not data.annotations.readable:
            # Samples without slots, objects or surfaces teach no reader: the memories are
            # retrained on what the parent's readers read.
            candidate.fit_on_encoder_of(parent, data.images, data.texts, data.targets)
        else:
            annotations = self._with_relit_photos(data, candidate.hyperparameters)
            candidate.fit(data.images, data.texts, data.targets, annotations)
        candidate.copy_review_thresholds(parent)
        changes = {"learned": len(data), "unlearned": 0, "needs_full_retrain": 0}
        return candidate, changes, [(sid, ContributionAction.LEARNED, None) for sid in data.ids]

    def _with_relit_photos(self, data: Batch, hyperparameters: Hyperparameters) -> Annotations:
        """The batch's annotations with the relit photos a slots reader of ``hyperparameters``
        learns from beside the photos (none when it asks for none)."""
        if hyperparameters.encoding != "slots" or not hyperparameters.relit_views:
            return data.annotations
        with self._sessions() as session:
            relit = relit_image_embeddings(
                session,
                data.photos,
                self._cache,
                self._photos,
                hyperparameters.relit_views,
                hyperparameters.relighting_strength,
            )
        return replace(data.annotations, relit_images=relit)

    def _rejected(self, learned: set[str]) -> list[str]:
        if not learned:
            return []
        with self._sessions() as session:
            # Every rejected id, matched here: binding thousands of learned ids costs more.
            rows = samples.rejected_ids(session)
        return [sample_id for sample_id in rows if sample_id in learned]

    def _holdout_batch(self) -> Batch:
        """The held-out samples, read and embedded again only when their ids changed (a
        stored sample's content never changes: a revision is a new sample)."""
        with self._sessions() as session:
            ids = samples.holdout_ids(session)
        if self._holdout is None or self._holdout.ids != ids:
            self._holdout = self._batch(samples.holdout_samples)
        return self._holdout

    def _right_of(self, version: str, recommender: ScanHDRecommender, holdout: Batch) -> Right:
        """:meth:`_right` of a parent, kept from the retrain that made it when it can be."""
        if self._scored is not None:
            scored_version, ids, right = self._scored
            if scored_version == version and ids == holdout.ids:
                return right
        return self._right(recommender, holdout)

    def _batch(self, read: Callable[[Session], list[Sample]]) -> Batch:
        """The samples ``read`` reads (a store function), embedded in the same transaction."""
        with self._sessions() as session, session.begin():  # keeps embeddings computed here
            rows = read(session)
            images = image_embeddings(session, rows, self._encoder, self._photos)
        texts = text_embeddings(self._encoder, [row.instruction for row in rows], self._texts)
        annotations = annotate(
            [row.slots for row in rows],
            [row.object_id for row in rows],
            [(row.attributes or {}).get("surface") for row in rows],
            self._encoder,
            lambda phrases: text_embeddings(self._encoder, phrases, self._texts),
            [(row.attributes or {}).get("size") for row in rows],
        )
        targets = np.asarray(
            [list(self._profile.encode(row.parameters).values()) for row in rows], dtype=np.int64
        ).reshape(len(rows), len(self._profile.parameters))
        return Batch(
            [row.id for row in rows],
            images,
            texts,
            targets,
            annotations,
            [row.key for row in rows],
            [row.photo_sha256 for row in rows],
        )

    def _right(self, recommender: ScanHDRecommender, holdout: Batch) -> Right:
        """Per held-out sample and parameter, whether the answer was right ``(n, P)``."""
        if not len(holdout):
            return np.zeros((0, len(self._profile.parameters)), dtype=np.bool_)
        right: Right = recommender.predict(holdout.images, holdout.texts) == holdout.targets
        return right

    def _exact_by_parameter(self, right: Right) -> dict[str, float]:
        """Each parameter's held-out Exact in percent (empty without held-out samples)."""
        if not len(right):
            return {}
        exact = 100.0 * right.mean(axis=0)
        return {
            name: round(float(share), 3)
            for name, share in zip(self._profile.names, exact, strict=True)
        }


def allowed_drop(
    parent: Shares,
    candidate: Shares,
    policy: RetrainPolicy,
    groups: Sequence[str | None] | None = None,
) -> float:
    """How far the candidate's held-out average Exact may fall below its parent's (points).

    ``parent`` and ``candidate`` ``(n,)`` are each held-out sample's percentage of parameters
    right; the difference of their means is measured on the same samples. Its standard error
    is clustered by ``groups`` (each sample's key): the views of one key share an instruction
    and move together, so they count as one observation, not 27. Without groups every sample
    is its own.
    """
    if len(parent) < 2:
        return policy.tolerance_points
    differences = candidate - parent
    labels = list(range(len(differences))) if groups is None else list(groups)
    deviations: dict[object, float] = {}
    for label, deviation in zip(labels, differences - differences.mean(), strict=True):
        deviations[label] = deviations.get(label, 0.0) + float(deviation)
    clusters = len(deviations)
    if clusters < 2:
        return policy.tolerance_points
    variance = sum(d * d for d in deviations.values()) / len(differences) ** 2
    standard_error = float(np.sqrt(variance * clusters / (clusters - 1)))
    return policy.tolerance_points + policy.noise_z * standard_error


def enqueue(sessions: sessionmaker[Session], kind: RetrainKind, actor: str) -> str:
    """Queue a retrain for ``scanhd worker``; its job id. :class:`ConflictError` when a retrain
    is already queued or running on any replica (the one-pending index decides a race)."""
    try:
        with transaction(sessions) as session:
            pending = retrain_jobs.pending_status(session)
            if pending is not None:
                raise ConflictError(f"a retrain is already {pending}")
            job = retrain_jobs.add_job(session, kind, actor, RetrainStatus.QUEUED)
            notify(session, RETRAIN_CHANNEL)
    except IntegrityError as exc:
        raise ConflictError("a retrain is already queued") from exc
    return job.id


def claim(sessions: sessionmaker[Session], policy: RetrainPolicy, worker: str) -> Started | None:
    """Take the lease and the job to run next (:meth:`Retrainer.execute` runs it); None when
    there is none or another worker holds the lease.

    A job still ``running`` when the lease is taken lost its worker (killed, or its machine
    stopped): it is marked ``abandoned`` and a retry of it runs now, unless it was itself a
    retry (a job that kills its worker twice waits for a person). Otherwise the oldest
    ``queued`` job runs.
    """
    with sessions() as session:
        pending = retrain_jobs.pending_status(session)
    if pending is None or (
        pending == RetrainStatus.RUNNING and leases.held(sessions, RETRAIN_LEASE)
    ):
        return None  # nothing to run, or its worker is alive: no write to the lease
    try:
        holder = _take_lease(sessions, policy, worker)
    except ConflictError:
        return None
    try:
        with transaction(sessions) as session:
            job = _next_job(session, holder)
            found = None if job is None else (job.id, job.kind)
    except BaseException:
        leases.release(sessions, RETRAIN_LEASE, holder)
        raise
    if found is None:
        leases.release(sessions, RETRAIN_LEASE, holder)
        return None
    job_id, kind = found
    return _started(sessions, policy, job_id, kind, holder)


def requeue(sessions: sessionmaker[Session], started: Started) -> None:
    """Give a begun retrain back to the queue (its worker is stopping); the next claim runs it
    from the start. The lease is released in the same transaction, so a candidate the retrain
    was about to store is dropped (it checks the lease first)."""
    started.heartbeat.stop()
    with transaction(sessions) as session:
        if leases.holds(session, RETRAIN_LEASE, started.holder):
            job = retrain_jobs.lock_job(session, started.job_id)
            if job is not None and job.status == RetrainStatus.RUNNING:
                job.status = RetrainStatus.QUEUED
                job.report = {**job.report, "requeued": {"at": utc_now().isoformat()}}
            leases.release_in(session, RETRAIN_LEASE, started.holder)


def _take_lease(sessions: sessionmaker[Session], policy: RetrainPolicy, actor: str) -> str:
    """The holder name of a retrain lease just taken; ConflictError when another holds it."""
    holder = f"{actor}:{uuid.uuid4().hex[:8]}"
    if not leases.acquire(sessions, RETRAIN_LEASE, holder, policy.takeover):
        raise ConflictError(
            f"a retrain is already running ({leases.held(sessions, RETRAIN_LEASE)})"
        )
    return holder


def _started(
    sessions: sessionmaker[Session],
    policy: RetrainPolicy,
    job_id: str,
    kind: RetrainKind,
    holder: str,
) -> Started:
    heartbeat = leases.Heartbeat(sessions, RETRAIN_LEASE, holder, policy.takeover, policy.heartbeat)
    return Started(job_id, kind, holder, heartbeat.start())


def _next_job(session: Session, holder: str) -> RetrainJob | None:
    """The job the lease's new ``holder`` runs, marked ``running`` (see :func:`claim`)."""
    # At most one job runs (the one-pending index), so at most one is abandoned here.
    for dead in _abandon_running(session, holder):
        if dead.retries is None:
            retry = retrain_jobs.add_job(
                session, dead.kind, dead.started_by, RetrainStatus.RUNNING, retries=dead.id
            )
            dead.report = {**dead.report, "retried_by": retry.id}
            return retry
    job = retrain_jobs.lock_oldest_queued(session)
    if job is not None:
        job.status, job.started_at = RetrainStatus.RUNNING, utc_now()
    return job


def _abandon_running(session: Session, found_by: str) -> list[RetrainJob]:
    """Mark every ``running`` job abandoned, saying when and why (``found_by`` took the lease);
    written at once, so that a job added after them finds the one-pending index free."""
    reason = (
        "its retrain stopped before recording an outcome (its lease heartbeat stopped); "
        f"found when {found_by} took the lease"
    )
    jobs = retrain_jobs.abandon_running(session, reason=reason, at=utc_now())
    for job in jobs:
        logger.warning("retrain job %s abandoned: %s", job.id, reason)
    return jobs


def _shares(right: Right) -> Shares:
    """Per sample, the percentage of its parameters answered right; their mean is the average
    Exact over parameters."""
    shares: Shares = 100.0 * right.mean(axis=1)
    return shares


def _percent(right: Shares) -> float:
    return round(float(right.mean()), 3) if len(right) else 0.0


def _lineage(session: Session, version: str) -> list[str]:
    """``version`` and its ancestors, newest first."""
    chain: list[str] = []
    current: str | None = version
    while current is not None and current not in chain:
        chain.append(current)
        current = versions.get_version(session, current).parent
    return chain


def _learned_state(
    session: Session, lineage: list[str]
) -> dict[str, tuple[str, list[float] | None]]:
    """Per sample, its latest action along the lineage and the weights it was learned with."""
    rank = {version: index for index, version in enumerate(lineage)}
    rows = contributions.contributions_of(session, lineage)
    state: dict[str, tuple[str, list[float] | None]] = {}
    best: dict[str, int] = {}
    for row in rows:
        position = rank[row.model_version]
        if row.sample_id not in best or position < best[row.sample_id]:
            best[row.sample_id] = position
            state[row.sample_id] = (row.action, row.weights)
    return state
