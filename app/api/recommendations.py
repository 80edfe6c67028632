"""``GET /v1/recommendations/{id}``: one stored recommendation with its feedback."""

from __future__ import annotations

from fastapi import APIRouter

from app.deps import ReaderCaller, SessionDep
from app.error_responses import errors
from app.public import recommendation_detail
from app.schemas import RecommendationDetail
from flywheel.store.records import get_recommendation

router = APIRouter(prefix="/v1/recommendations", tags=["recommend"])


@router.get(
    "/{recommendation_id}",
    response_model=RecommendationDetail,
    summary="One recommendation and the feedback on it",
    responses=errors(401, 403, 404, 503),
)
def read_recommendation(
    recommendation_id: str, session: SessionDep, caller: ReaderCaller
) -> RecommendationDetail:
    """A cell key sees only the recommendations it asked for, unless it was granted every
    cell's (``scanhd keys create --all-cells``); another cell's answers 404."""
    row = get_recommendation(session, recommendation_id, of_key=caller.recommendations_of)
    return recommendation_detail(row)
