"""Who is asking and how: the client address and whether the request came over HTTPS.

Behind a reverse proxy every request's peer is the proxy, so rate limits keyed by the peer would
treat all visitors as one. The forwarded headers are believed only when the operator names the
header (``IMPLIED_TRUSTED_PROXY_HEADER``) and the peer is one of ``IMPLIED_TRUSTED_PROXIES``:
otherwise anyone could pick their own address by sending the header.
"""

from __future__ import annotations

from starlette.requests import Request


def _settings(request: Request):
    return request.app.state.settings


def _peer(request: Request) -> str | None:
    return request.client.host if request.client else None


def _via_trusted_proxy(request: Request) -> bool:
    """Whether the forwarded headers of this request may be believed."""
    settings = _settings(request)  # (a test's stand-in settings may lack them: no proxy)
    return bool(getattr(settings, "trusted_proxy_header", None)) and \
        _peer(request) in getattr(settings, "trusted_proxies", ())


def client_address(request: Request) -> str | None:
    """The client's address: the trusted proxy's right-most forwarded entry, else the peer."""
    if _via_trusted_proxy(request):
        forwarded = request.headers.get(_settings(request).trusted_proxy_header, "")
        entries = [e.strip() for e in forwarded.split(",") if e.strip()]
        if entries:
            return entries[-1][:64]  # the entry the trusted proxy appended itself
    return _peer(request)


def is_https(request: Request) -> bool:
    """Whether the browser talks HTTPS: directly, or to the trusted proxy that says so."""
    if request.url.scheme == "https":
        return True
    if _via_trusted_proxy(request):
        proto = request.headers.get(_settings(request).trusted_proxy_proto_header, "")
        return proto.split(",")[0].strip().lower() == "https"
    return False
