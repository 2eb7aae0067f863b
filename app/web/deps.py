"""Typed FastAPI dependencies: a DB session per request from the app's sessionmaker."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from app.db.engine import read_only


def get_db(request: Request) -> Iterator[Session]:
    """One SQLAlchemy session per request (the flow commits its own transactions)."""
    with request.app.state.sessionmaker() as db:
        yield db


SessionDep = Annotated[Session, Depends(get_db)]


def get_read_db(request: Request) -> Iterator[Session]:
    """A session for a request that only reads: it never takes the write lock (issue 12)."""
    with request.app.state.sessionmaker() as db:
        read_only(db)
        yield db

