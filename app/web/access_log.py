"""The access log without who took part (issue 20): no client address, no query string.

The consent text says IP addresses are not stored, yet uvicorn's access log wrote each request's
client address with its full URL, and the study link's query string carries the PROLIFIC_PID:
one line tied a person's recruitment id to their address. This filter on ``uvicorn.access``
(which gunicorn's uvicorn workers use too) writes ``-`` for the address and drops the query
string, unless the operator turns either on (``IMPLIED_ACCESS_LOG_CLIENT_ADDRESSES``,
``IMPLIED_ACCESS_LOG_QUERY_STRINGS``). Session tokens in paths are redacted by
`app.web.middleware.TokenRedactor`.
"""

from __future__ import annotations

import logging

ACCESS_LOGGER = "uvicorn.access"


class AccessPrivacy(logging.Filter):
    """Blank the client address and cut the query string of uvicorn's access records."""

    def __init__(self, addresses: bool = False, queries: bool = False) -> None:
        super().__init__()
        self.addresses, self.queries = addresses, queries

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) >= 3:  # (client, method, path, version, status)
            client, method, path, *rest = args
            if not self.addresses:
                client = "-"
            if not self.queries and isinstance(path, str):
                path = path.split("?", 1)[0]
            record.args = (client, method, path, *rest)
        return True

    @classmethod
    def install(cls, addresses: bool = False, queries: bool = False) -> AccessPrivacy:
        """Attach to the access logger, replacing an earlier one (a new app's settings)."""
        logger = logging.getLogger(ACCESS_LOGGER)
        for old in [f for f in logger.filters if isinstance(f, cls)]:
            logger.removeFilter(old)
        new = cls(addresses, queries)
        logger.addFilter(new)
        return new
