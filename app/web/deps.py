"""Typed FastAPI dependencies: a DB session per request from the app's sessionmaker."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session


def get_db(request: Request) -> Iterator[Session]:
    """One SQLAlchemy session per request (the flow commits its own transactions)."""
    with request.app.state.sessionmaker() as db:
        yield db


SessionDep = Annotated[Session, Depends(get_db)]
