"""The admin area, mounted at /admin: one router per resource (app.admin.routers), joined here.

login (and logout), studies (index, config upload, study page, Data pages), sessions (table,
record, pictures, clips, charts, exclusion, withdrawal), exports (jobs, downloads, payments), audit.
Every route needs an admin/experimenter login (participants' tokens never count); every POST
needs the CSRF token. Pages are server-rendered; the sessions table refreshes through htmx.
"""

from __future__ import annotations

from fastapi import APIRouter

from app.admin.routers import audit, exports, login, sessions, studies

router = APIRouter()
# the resources' routes themselves (each already under /admin), so this router lists every route
router.routes.extend(route for resource in (login, studies, sessions, exports, audit)
                     for route in resource.router.routes)
