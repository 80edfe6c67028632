"""Answering one recommendation request: decode, embed, infer, store.

Kept apart from the routes so that HTTP handlers only translate. Each stage is timed; the
timings go into the ``Server-Timing`` header and the benchmark's breakdown.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.registry import LoadedModel, ModelRegistry
from flywheel.review.live import PENDING
from flywheel.store.keys import Caller
from flywheel.store.models import RecommendationRecord
from flywheel.store.photos import PhotoStore
from flywheel.store.records import find_recommendation_by_idempotency, idempotency_key
from scanhd.encoders.base import Encoder, FloatArray
from scanhd.images import decode_image
from scanhd.recommender import Recommendation
from scanhd.validation import check_instruction

TEXT_PROJECTION_CACHE_SIZE = 256
"""Instruction projections kept per worker for the serving version (40 KB each at D = 10,000)."""


@dataclass(frozen=True)
class RecommendInput:
    image: bytes
    instruction: str
    cell_id: str | None = None
    client_request_id: str | None = None


@dataclass
class Timings:
    """Milliseconds spent per stage of one request."""

    stages: dict[str, float] = field(default_factory=dict)

    def measure(self, stage: str, start: float) -> float:
        now = time.perf_counter()
        self.stages[stage] = self.stages.get(stage, 0.0) + (now - start) * 1000
        return now

    def header(self) -> str:
        return ", ".join(f"{name};dur={value:.2f}" for name, value in self.stages.items())


@dataclass(frozen=True)
class Answer:
    record: RecommendationRecord
    timings: Timings
    replayed: bool


class Recommending:
    """Everything ``/v1/recommend`` needs, shared by the requests of one worker."""

    def __init__(
        self,
        sessions: sessionmaker[Session],
        registry: ModelRegistry,
        encoder: Encoder,
        photos: PhotoStore,
        *,
        max_image_bytes: int,
        max_image_pixels: int,
        text_cache_size: int,
    ) -> None:
        self._sessions = sessions
        self._registry = registry
        self._encoder = encoder
        self._photos = photos
        self._max_image_bytes = max_image_bytes
        self._max_image_pixels = max_image_pixels
        self.embed_text: Callable[[str], FloatArray] = lru_cache(maxsize=text_cache_size)(
            self._embed_text
        )
        self._text_projections: tuple[str, Callable[[str], FloatArray]] | None = None

    def recommend(self, request: RecommendInput, caller: Caller) -> Answer:
        """Answer (or replay) one request; bad input raises before anything is stored."""
        started = time.perf_counter()
        timings = Timings()
        key = idempotency_key(caller.key_id, request.cell_id, request.client_request_id)
        with self._sessions() as session:
            earlier = find_recommendation_by_idempotency(session, key)
        if earlier is not None:
            return Answer(earlier, timings, replayed=True)
        instruction = check_instruction(request.instruction)
        image = decode_image(
            request.image,
            name="image",
            max_bytes=self._max_image_bytes,
            max_pixels=self._max_image_pixels,
            min_size=self._encoder.decode_size,
        )
        mark = timings.measure("decode", started)
        image_embedding = self._encoder.encode_images([image])
        self.embed_text(instruction)  # MiniLM on a new instruction; cached after
        mark = timings.measure("encode", mark)
        model = self._registry.current
        recommendation = self._infer(model, image_embedding, instruction)
        mark = timings.measure("inference", mark)
        output = recommendation.to_json(model.version)
        record = RecommendationRecord(
            api_key_id=caller.key_id,
            cell_id=request.cell_id,
            idempotency_key=key,
            instruction=instruction,
            model_version=model.version,
            parameters=output["parameters"],
            review_recommended=recommendation.review_recommended,
            review_uncertainty=recommendation.uncertainty,
            # Whether it becomes a review item is decided off the request (flywheel.review.live).
            review_triage=PENDING if recommendation.review_recommended else None,
            latency_ms=0.0,
        )
        # Bad uploads failed above, so only a decoded photo is ever written; a file left by a
        # failed transaction is harmless (content-addressed, reused by the next put).
        try:
            with self._sessions() as session, session.begin():
                record.photo_sha256 = self._photos.put(session, request.image)
                record.latency_ms = round((time.perf_counter() - started) * 1000, 3)
                session.add(record)
        except IntegrityError:
            # The same client request id raced in from another thread or replica.
            with self._sessions() as session:
                earlier = find_recommendation_by_idempotency(session, key)
            if earlier is None:
                raise
            return Answer(earlier, timings, replayed=True)
        timings.measure("storage", mark)
        return Answer(record, timings, replayed=False)

    def _embed_text(self, instruction: str) -> FloatArray:
        embedding = self._encoder.encode_texts([instruction])
        embedding.setflags(write=False)
        return embedding

    def _infer(
        self, model: LoadedModel, image_embedding: FloatArray, instruction: str
    ) -> Recommendation:
        """``model.recommender.recommend`` for one pair, with the instruction's projection
        (a 384 x 10,000 product, the larger half of the inference) cached per model version."""
        recommender = model.recommender
        encoder = recommender.encoder_
        cached = self._text_projections
        if cached is None or cached[0] != model.version:

            def project(text: str) -> FloatArray:
                projection = encoder.project_texts(self.embed_text(text))
                projection.setflags(write=False)
                return projection

            cached = (model.version, lru_cache(maxsize=TEXT_PROJECTION_CACHE_SIZE)(project))
            self._text_projections = cached  # a request on another version swaps it back
        hypervectors = encoder.combine(
            encoder.project_images(image_embedding), cached[1](instruction)
        )
        return recommender.recommend_from_scores(
            recommender.scores_from_hypervectors(hypervectors)
        )[0]
