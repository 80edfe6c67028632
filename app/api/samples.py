"""The triplet store, read-only (role ``reviewer``): samples, their history and photos."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import Response

from app.deps import PhotoReader, ReviewerCaller, SessionDep, StateDep
from app.error_responses import errors
from app.photo_response import photo_response
from app.public import sample_detail, sample_public
from app.schemas import MAX_OFFSET, SampleDetail, SamplesPublic
from flywheel.store import samples
from flywheel.store.vocabulary import Provenance, SampleStatus

router = APIRouter(prefix="/v1/samples", tags=["samples"])


@router.get(
    "",
    response_model=SamplesPublic,
    summary="Samples, newest first, filtered by status, provenance or key",
    responses=errors(401, 403, 503),
)
def list_samples(
    session: SessionDep,
    caller: ReviewerCaller,
    status: SampleStatus | None = None,
    provenance: Provenance | None = None,
    key: Annotated[str | None, Query(max_length=200)] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
) -> SamplesPublic:
    page = samples.list_samples(
        session, status=status, provenance=provenance, key=key, limit=limit, offset=offset
    )
    return SamplesPublic(data=[sample_public(row) for row in page.samples], count=page.count)


@router.get(
    "/{sample_id}",
    response_model=SampleDetail,
    summary="One sample with every change made to it",
    responses=errors(401, 403, 404, 503),
)
def read_sample(sample_id: str, session: SessionDep, caller: ReviewerCaller) -> SampleDetail:
    row = samples.get_sample(session, sample_id)
    return sample_detail(row, samples.history(session, sample_id))


@router.get(
    "/{sample_id}/photo",
    summary="The sample's photo (a reviewer's key, or a signed link from a task export)",
    response_class=Response,
    responses={
        200: {"content": {"image/jpeg": {"schema": {"type": "string", "format": "binary"}}}},
        **errors(401, 403, 404, 503),
    },
)
def read_photo(
    sample_id: str, session: SessionDep, state: StateDep, reader: PhotoReader
) -> Response:
    row = samples.get_sample(session, sample_id)
    return photo_response(state.photos.open(session, row.photo_sha256, sample_id=row.id))
