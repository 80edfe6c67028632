"""A sample's photo streamed from the configured store, and a photo whose bytes were deleted by
hand: a 404 naming the sample, never a 500, on the API and on the review page (both databases:
the directory store on SQLite, the database store on PostgreSQL)."""

from __future__ import annotations

from sqlalchemy import delete

from flywheel.store.models import PhotoChunk, Sample
from tests.app.service.conftest import Service
from tests.app.service.errors import assert_error
from tests.app.web.conftest import queue_saturated_scan, review_item_of


def delete_photo_bytes(service: Service, sha256: str) -> None:
    """An operator's ``rm`` of the photo file, or ``DELETE`` of its rows."""
    files = list((service.data_dir / "photos").rglob(f"{sha256}.*"))
    for file in files:
        file.unlink()
    with service.session() as session, session.begin():
        rows = session.scalars(
            delete(PhotoChunk).where(PhotoChunk.sha256 == sha256).returning(PhotoChunk.seq)
        ).all()
    assert files or rows, "the photo was in neither store"


def test_a_photo_deleted_by_hand_is_a_404_naming_the_sample(service: Service, photo: bytes) -> None:
    sample_id = queue_saturated_scan(service.client, service.keys["cell"], photo)
    item = review_item_of(service.client, service.keys["reviewer"], sample_id)
    route = f"/v1/samples/{sample_id}/photo"
    served = service.client.get(route, headers=service.headers("reviewer"))
    assert (served.status_code, served.content) == (200, photo)
    assert served.headers["content-length"] == str(len(photo))
    with service.session() as session:
        sample = session.get(Sample, sample_id)
        assert sample is not None

    delete_photo_bytes(service, sample.photo_sha256)

    error = assert_error(
        service.client.get(route, headers=service.headers("reviewer")), 404, "photo_missing"
    )
    assert sample_id in error["message"] and error["field"] == "sample_id"
    signed_in = service.client.post(
        "/review/sign-in", data={"api_key": service.keys["reviewer"]}, follow_redirects=False
    )
    assert signed_in.status_code == 303
    page = service.client.get(f"/review/items/{item['id']}/photo")
    assert page.status_code == 404
    assert sample_id in page.text
