"""Answering one recommendation request: decode, embed, infer, store.

Kept apart from the routes so that HTTP handlers only translate. Each stage is timed; the
timings go into the ``Server-Timing`` header and the benchmark's breakdown.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.registry import ModelRegistry
from flywheel.store.keys import Caller
from flywheel.store.models import RecommendationRecord
from flywheel.store.photos import PhotoStore
from flywheel.store.records import (
    add_recommendation,
    find_recommendation_by_idempotency,
    idempotency_key,
)
from flywheel.store.vocabulary import Triage
from scanhd.encoders.base import Encoder
from scanhd.images import decode_image
from scanhd.serving import Inference
from scanhd.validation import check_instruction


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
        self._inference = Inference(encoder, text_cache_size=text_cache_size)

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
        self._inference.embed_instructions([instruction])  # MiniLM on a new one; cached after
        mark = timings.measure("encode", mark)
        model = self._registry.current
        recommendation = self._inference.recommend(
            model.recommender, image_embedding, [instruction]
        )[0]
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
            review_triage=Triage.PENDING if recommendation.review_recommended else None,
            latency_ms=0.0,
        )
        # Bad uploads failed above, so only a decoded photo is ever written; a file left by a
        # failed transaction is harmless (content-addressed, reused by the next put).
        try:
            with self._sessions() as session, session.begin():
                record.photo_sha256 = self._photos.put(session, request.image)
                record.latency_ms = round((time.perf_counter() - started) * 1000, 3)
                add_recommendation(session, record)
        except IntegrityError:
            # The same client request id raced in from another thread or replica.
            with self._sessions() as session:
                earlier = find_recommendation_by_idempotency(session, key)
            if earlier is None:
                raise
            return Answer(earlier, timings, replayed=True)
        timings.measure("storage", mark)
        return Answer(record, timings, replayed=False)
