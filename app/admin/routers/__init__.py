"""The admin area's routers, one per resource, each under /admin (app.admin.routes joins them)."""

from fastapi import APIRouter


def admin_router() -> APIRouter:
    """A resource's router: its paths under /admin, out of the API schema."""
    return APIRouter(prefix="/admin", tags=["admin"], include_in_schema=False)
