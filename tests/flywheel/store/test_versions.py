import hashlib
import json

import pytest
from sqlalchemy.orm import Session, sessionmaker

from flywheel.errors import ConflictError, NotFoundError
from flywheel.store import versions
from flywheel.store.database import transaction
from flywheel.store.models import ActiveModel
from scanhd.encoders import ClipEncoder
from scanhd.encoders.lite import LiteEncoder
from tests.flywheel.store.conftest import manifest
from tests.tiny_clip import save_tiny_clip_weights, tiny_clip_config


def test_a_version_keeps_its_artifact_and_lineage(sessions: sessionmaker[Session]) -> None:
    artifact = bytes(range(256)) * 40
    with transaction(sessions) as session:
        versions.add_version(session, artifact, manifest("v1"), note="first")
        versions.add_version(session, b"other", manifest("v2", parent="v1"))
    with sessions() as session:
        row = versions.get_version(session, "v1", with_artifact=True)
        assert row.artifact == artifact
        assert row.artifact_sha256 == hashlib.sha256(artifact).hexdigest()
        assert (row.encoder_name, row.encoder_fingerprint) == ("lite", "lite:test")
        assert (row.profile_name, row.samples, row.note) == ("keyence-ljx8200", 12, "first")
        assert row.metrics["validation"]["average"]["exact"] == 61.5
        assert versions.get_version(session, "v2").parent == "v1"


def test_versions_are_listed_newest_first(sessions: sessionmaker[Session]) -> None:
    for name in ("a", "b", "c"):
        with transaction(sessions) as session:
            versions.add_version(session, name.encode(), manifest(name))
    with sessions() as session:
        assert [row.version for row in versions.list_versions(session)] == ["c", "b", "a"]


def test_a_version_is_recorded_once(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        versions.add_version(session, b"x", manifest("v1"))
    with transaction(sessions) as session, pytest.raises(ConflictError, match="already exists"):
        versions.add_version(session, b"y", manifest("v1"))


def test_one_row_names_the_active_version(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        assert versions.active_version(session) is None
        versions.add_version(session, b"x", manifest("v1"))
        versions.add_version(session, b"y", manifest("v2"))
        versions.set_active(session, "v1", "first start")
    with transaction(sessions) as session:
        assert versions.active_version(session) == "v1"
        versions.set_active(session, "v2", "admin")
    with sessions() as session:
        assert versions.active_version(session) == "v2"
        rows = session.query(ActiveModel).all()
        assert [(row.version, row.activated_by) for row in rows] == [("v2", "admin")]


def test_unknown_versions_are_not_found(sessions: sessionmaker[Session]) -> None:
    with transaction(sessions) as session:
        versions.add_version(session, b"x", manifest("v1"))
        versions.set_active(session, "v1", "test")
    with transaction(sessions) as session, pytest.raises(NotFoundError, match="nope"):
        versions.set_active(session, "nope", "admin")
    with sessions() as session:
        assert versions.active_version(session) == "v1"
        with pytest.raises(NotFoundError):
            versions.get_version(session, "nope")


@pytest.fixture(scope="module")
def fingerprints(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Each encoder's fingerprint; the CLIP one under an architecture name as long as open_clip's
    longest (ViT-H-14-378-quickgelu, 22 characters)."""
    folder = tmp_path_factory.mktemp("clip")
    config = folder / "plant-vit-h-14-378-quickgelu.json"
    config.write_text(json.dumps(tiny_clip_config()))
    weights = save_tiny_clip_weights(config, folder / "weights.pt", seed=0)
    return {
        "lite": LiteEncoder().fingerprint(),
        "clip": ClipEncoder(str(config), weights).fingerprint(),
    }


def test_a_version_keeps_the_whole_fingerprint_of_either_encoder(
    sessions: sessionmaker[Session], fingerprints: dict[str, str]
) -> None:
    with transaction(sessions) as session:
        for name, fingerprint in fingerprints.items():
            versions.add_version(session, b"artifact", manifest(name, fingerprint=fingerprint))
    with sessions() as session:
        for name, fingerprint in fingerprints.items():
            assert versions.get_version(session, name).encoder_fingerprint == fingerprint
