"""The flywheel's figures: a page of charts at ``/review/stats`` for reviewers signed in, and the
same figures as JSON at ``/v1/review/stats`` for tools (reviewer or admin key).

Registered before the review API, whose ``/v1/review/{item_id}`` would otherwise take ``stats``
for an item id.
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import Response

from app.deps import ReviewerCaller, SessionDep, StateDep
from app.error_responses import errors
from app.web.review_page import PageCaller, PageRoute, page
from app.web.stats_view import stats_figures
from flywheel.store.stats import FlywheelStats, flywheel_stats

api = APIRouter(prefix="/v1/review", tags=["review"])
pages = APIRouter(prefix="/review", include_in_schema=False, route_class=PageRoute)


@api.get(
    "/stats",
    response_model=FlywheelStats,
    summary="The flywheel's figures: queue and verdicts over time, alarms, models, retrains",
    responses=errors(401, 403, 503),
)
def read_stats(session: SessionDep, caller: ReviewerCaller) -> FlywheelStats:
    return flywheel_stats(session)


@pages.get("/stats")
def stats_page(
    request: Request, state: StateDep, session: SessionDep, caller: PageCaller
) -> Response:
    stats = flywheel_stats(session)
    figures = stats_figures(stats, state.profile.names)
    return page(request, "stats.html", {"figures": figures})


router = APIRouter()
router.include_router(api)
router.include_router(pages)
