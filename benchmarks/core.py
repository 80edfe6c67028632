"""Benchmark of the ML core on this machine: hypervector inference, encoders, training.

Run with ``make bench``. Prints each figure beside its target, measured in this one run:

- hypervector inference (projection plus the five memories, D = 10,000): single-query
  latency (target <= 1 ms) and batched throughput (target >= 5,000 queries/s);
- lite encoder cost per photo and per instruction, beside the hypervector cost;
- embedding the default world with the lite encoder (target <= 5 min, cached on disk by
  content) and training on it from cached embeddings (target <= 60 s).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from benchmarks.figures import at_least, at_most, percentiles_ms, row, section
from flywheel.synth.world import default_world
from scanhd.dataset import Dataset, read_dataset
from scanhd.encoders.cache import EmbeddingCache
from scanhd.encoders.lite import LiteEncoder
from scanhd.hyperparameters import Hyperparameters
from scanhd.images import read_image
from scanhd.intent.annotations import Annotations
from scanhd.profile import load_profile
from scanhd.recommender import ScanHDRecommender
from scanhd.training import TrainingConfig, embed_dataset, train


def random_annotations(rng: np.random.Generator, n: int, text_dim: int) -> Annotations:
    """``n`` samples' annotations drawn from vocabularies of the default world's sizes."""

    def draw(prefix: str, size: int) -> list[str | None]:
        return [f"{prefix}{i}" for i in rng.integers(0, size, n)]

    regions = draw("region ", 60)
    return Annotations(
        {"coverage": draw("c", 2), "detail": draw("d", 3), "target": regions},
        draw("object ", 16),
        draw("s", 4),
        {str(r): rng.normal(size=text_dim).astype(np.float32) for r in set(regions)},
    )


def bench_inference(image_dim: int, text_dim: int, dim: int) -> float:
    """Returns the single-query latency in ms: scores and the joint decoding of the answer.

    Random labels make every one of the 243 configurations known, the joint decoding's worst
    case; random annotations with the default world's vocabulary sizes (60 regions, 16
    objects) give the readers of the slots encoding their size. Random embeddings have no
    photos to relight; relit views change the photo reader's fit, not its size.
    """
    profile = load_profile()
    rng = np.random.default_rng(0)
    images = rng.normal(size=(2048, image_dim)).astype(np.float32)
    texts = rng.normal(size=(2048, text_dim)).astype(np.float32)
    targets = rng.integers(0, 3, size=(2048, 5))
    recommender = ScanHDRecommender(profile, Hyperparameters(dim=dim, epochs=0, relit_views=0))
    recommender.partial_fit(images, texts, targets, random_annotations(rng, 2048, text_dim))
    for _ in range(50):
        recommender.decide(recommender.scores(images[:1], texts[:1]))
    samples = []
    for i in range(2000):
        start = time.perf_counter()
        query = slice(i % 2048, i % 2048 + 1)
        recommender.decide(recommender.scores(images[query], texts[query]))
        samples.append(time.perf_counter() - start)
    single_ms, p99_ms = percentiles_ms(samples, (50, 99))
    start = time.perf_counter()
    rounds = 5
    for _ in range(rounds):
        for begin in range(0, 2048, 512):
            block = slice(begin, begin + 512)
            recommender.decide(recommender.scores(images[block], texts[block]))
    throughput = rounds * 2048 / (time.perf_counter() - start)
    section(
        f"hypervector inference (D={dim}, d_o={image_dim}, d_t={text_dim}, 5 memories, "
        "joint decoding)"
    )
    row("single query, median", single_ms, "ms", at_most(1))
    row("single query, p99", p99_ms, "ms")
    row("batched (512 per call)", throughput, "queries/s", at_least(5000))
    return single_ms


def bench_encoders(encoder: LiteEncoder, photo: Path, hypervector_ms: float) -> None:
    image = read_image(photo)
    texts = [f"check the solder joints up close, item {i}" for i in range(64)]
    encoder.encode_images([image])
    encoder.encode_texts(texts[:1])
    start = time.perf_counter()
    for _ in range(50):
        encoder.encode_images([image])
    photo_ms = 1e3 * (time.perf_counter() - start) / 50
    start = time.perf_counter()
    for text in texts:
        encoder.encode_texts([text])
    text_ms = 1e3 * (time.perf_counter() - start) / len(texts)
    start = time.perf_counter()
    encoder.encode_texts(texts)
    batched_text_ms = 1e3 * (time.perf_counter() - start) / len(texts)
    section("encoders (lite) beside the hypervector step")
    row("photo descriptor, per 640x480 photo", photo_ms, "ms")
    row("MiniLM, per instruction (one at a time)", text_ms, "ms")
    row("MiniLM, per instruction (batch of 64)", batched_text_ms, "ms")
    row("hypervector inference, per query", hypervector_ms, "ms")
    total = photo_ms + text_ms + hypervector_ms
    row("share of the hypervector step in one answer", 100 * hypervector_ms / total, "%")


def bench_world(dataset: Dataset, data_dir: Path, encoder: LiteEncoder) -> None:
    profile = load_profile()
    cache = EmbeddingCache(data_dir / "embeddings", encoder)
    start = time.perf_counter()
    embed_dataset(dataset, cache, progress=True)
    embed_s = time.perf_counter() - start
    start = time.perf_counter()
    embed_dataset(dataset, cache, progress=False)
    cached_s = time.perf_counter() - start
    start = time.perf_counter()
    result = train(dataset, profile, encoder, cache, TrainingConfig(), progress=False)
    train_s = time.perf_counter() - start
    section(f"default world ({len(dataset)} samples)")
    row(
        "embedding with the lite encoder (this run)",
        embed_s,
        "s",
        at_most(300),
        note="0 if already cached",
    )
    row("reading cached embeddings", cached_s, "s")
    row("training from cached embeddings", train_s, "s", at_most(60))
    row("validation average Exact", result.metrics["validation"]["average"]["exact"], "%")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--data-dir", type=Path, default=Path("var"))
    parser.add_argument("--dim", type=int, default=10_000)
    arguments = parser.parse_args()
    encoder = LiteEncoder()
    single_ms = bench_inference(encoder.image_dim, encoder.text_dim, arguments.dim)
    dataset = read_dataset(default_world(arguments.data_dir), load_profile())
    bench_encoders(encoder, dataset.samples[0].image, single_ms)
    bench_world(dataset, arguments.data_dir, encoder)


if __name__ == "__main__":
    main()
