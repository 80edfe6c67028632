"""A real service per test: the app from create_app, a migrated database on each backend, a data
dir in tmp_path, the small trained model registered and active, and one key per role."""

from __future__ import annotations

import copy
import io
import json
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.main import create_app
from app.process_state import ProcessState
from app.settings import Settings
from app.state import ServiceState
from app.worker.loop import FlywheelWorker
from flywheel.store import keys, versions
from flywheel.store.database import make_engine, session_factory, sqlite_url, transaction, upgrade
from flywheel.store.models import PhotoChunk
from scanhd import artifact

ROLES = ("cell", "reviewer", "admin")


@dataclass(frozen=True)
class Artifact:
    """A model artifact's bytes and its manifest."""

    data: bytes
    manifest: dict[str, Any]

    @property
    def version(self) -> str:
        return str(self.manifest["version"])

    def variant(self, **changes: Any) -> Artifact:
        """The same arrays under a changed manifest (another version, parent or encoder)."""
        loaded = artifact.load(self.data)
        manifest = copy.deepcopy(loaded.manifest)
        for path, value in changes.items():
            target = manifest
            *parents, last = path.split("__")
            for name in parents:
                target = target[name]
            target[last] = value
        return Artifact(artifact.to_bytes(loaded.recommender, manifest), manifest)

    def with_damaged_array(self) -> Artifact:
        """The same manifest over an array whose bytes no longer match its checksum."""
        source = zipfile.ZipFile(io.BytesIO(self.data))
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as target:
            for member in source.namelist():
                content = source.read(member)
                if member.endswith(".npy"):
                    content = content[:-1] + bytes([content[-1] ^ 0xFF])
                target.writestr(member, content)
        return Artifact(buffer.getvalue(), self.manifest)


@pytest.fixture(scope="session")
def model(small_model: Path) -> Artifact:
    data = small_model.read_bytes()
    return Artifact(data, artifact.load(data).manifest)


@pytest.fixture(scope="session")
def second_model(model: Artifact) -> Artifact:
    return model.variant(version=f"{model.version}-b", parent=model.version)


@pytest.fixture(scope="session")
def world_photos(small_world: Path) -> list[Path]:
    lines = (small_world / "manifest.jsonl").read_text(encoding="utf-8").splitlines()
    return [small_world / json.loads(line)["image"] for line in lines[:8]]


@pytest.fixture(scope="session")
def photo(world_photos: list[Path]) -> bytes:
    """A 640x480 JPEG of the small world."""
    return world_photos[0].read_bytes()


def register(url: str, *models: Artifact, active: str | None = None) -> None:
    engine = make_engine(url)
    try:
        with transaction(session_factory(engine)) as session:
            for item in models:
                versions.add_version(session, item.data, item.manifest)
            if active is not None:
                versions.set_active(session, active, "test")
    finally:
        engine.dispose()


def create_keys(url: str, *names: tuple[str, str]) -> dict[str, str]:
    """Plain keys by name for (role, name) pairs."""
    engine = make_engine(url)
    try:
        with transaction(session_factory(engine)) as session:
            return {name: keys.create_key(session, role, name)[1] for role, name in names}
    finally:
        engine.dispose()


@dataclass
class Service:
    client: TestClient
    keys: dict[str, str]
    data_dir: Path

    @property
    def state(self) -> ServiceState:
        state: ServiceState = self.client.app.state.scanhd  # type: ignore[attr-defined]
        return state

    def headers(self, name: str) -> dict[str, str]:
        return {"X-API-Key": self.keys[name]}

    def count(self, model: type) -> int:
        with self.state.sessions() as session:
            return int(session.scalar(select(func.count()).select_from(model)) or 0)

    def session(self) -> Session:
        return self.state.sessions()

    def stored_photos(self) -> list[str]:
        """The sha256 of every photo whose bytes are kept, in either photo store (files under
        the data dir, or rows in the database), with or without a ``photos`` row."""
        root = self.data_dir / "photos"
        files = [path.stem for path in root.rglob("*") if path.is_file()] if root.exists() else []
        with self.session() as session:
            rows = session.scalars(select(PhotoChunk.sha256).distinct()).all()
        return sorted([*files, *rows])

    def recommend(
        self,
        image: bytes,
        instruction: str = "check the solder joints up close",
        *,
        key: str = "cell",
        **fields: str,
    ) -> Any:
        return self.client.post(
            "/v1/recommend",
            files={"image": ("photo.jpg", image, "image/jpeg")},
            data={"instruction": instruction, **fields},
            headers=self.headers(key),
        )


@contextmanager
def running(
    url: str, data_dir: Path, service_keys: dict[str, str], **settings: Any
) -> Iterator[Service]:
    """The app on ``url`` with its lifespan running."""
    app = create_app(Settings(data_dir=data_dir, database_url=url, **settings))
    with TestClient(app) as client:
        yield Service(client, service_keys, data_dir)


def worker_of(service: Service) -> FlywheelWorker:
    """A ``scanhd worker`` in this process on the service's database, encoder and outage log,
    its loops not started (``tests.app.service.worker_process`` starts a real one)."""
    state = service.state
    return FlywheelWorker(
        ProcessState(
            state.settings,
            state.engine,
            state.sessions,
            state.profile,
            state.encoder,
            state.photos,
            state.outage,
        )
    )


@contextmanager
def worker_beside(service: Service) -> Iterator[FlywheelWorker]:
    """:func:`worker_of`'s loops running for the block."""
    worker = worker_of(service)
    worker.start()
    try:
        yield worker
    finally:
        worker.stop()


def role_keys(url: str) -> dict[str, str]:
    return create_keys(url, *((role, role) for role in ROLES), ("cell", "cell-b"))


@pytest.fixture
def service(backend: str, tmp_path: Path, model: Artifact) -> Iterator[Service]:
    register(backend, model, active=model.version)
    with running(backend, tmp_path / "data", role_keys(backend)) as started:
        yield started


@contextmanager
def running_on_sqlite(root: Path, model: Artifact, **settings: Any) -> Iterator[Service]:
    """The app on a new SQLite file under ``root`` with ``model`` active and these settings."""
    url = sqlite_url(root / "scanhd.db")
    upgrade(url)
    register(url, model, active=model.version)
    with running(url, root / "data", role_keys(url), **settings) as started:
        yield started


@pytest.fixture(scope="module")
def sqlite_service(tmp_path_factory: pytest.TempPathFactory, model: Artifact) -> Iterator[Service]:
    """One service on SQLite for a module whose tests involve the database in no way of their
    own (headers, the docs page)."""
    with running_on_sqlite(tmp_path_factory.mktemp("service"), model) as started:
        yield started
