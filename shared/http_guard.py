"""Who may use one of the stack's HTTP endpoints (a bridge's ``--http``, the console's page): the one
guard in front of every request.

- **Loopback by default.** An endpoint on any other address is reachable by whoever reaches this
  machine, so it needs a token: without one (``SAR_HTTP_TOKEN``, or the console's ``--token``; at least
  :data:`MIN_TOKEN` characters) it refuses to start (:func:`check_exposure`, exit 2). ``sar secure
  init`` makes one (``http-token``).
- **A token, when set, on every request**, wherever the endpoint listens: ``Authorization: Bearer
  <token>``, compared in constant time; 401 otherwise. A page (the console) may also take it as a
  cookie: opening ``/?token=<token>`` once sets it (HttpOnly, SameSite=Strict).
- **No cross-origin requests.** A web page the robot's user opens may POST to ``127.0.0.1`` (a "simple"
  request needs no CORS preflight), so a request a browser marks as from another site (``Sec-Fetch-Site``
  other than ``same-origin`` / ``none``) or whose ``Origin`` is not the endpoint's own is 403. So is a
  loopback endpoint asked under a name that is not loopback (``Host``), which is how DNS rebinding would
  make another site's page look same-origin. curl and scripts send no Origin or Sec-Fetch-Site. Nothing
  answers CORS preflights. An endpoint may also ask that whatever changes something be JSON (the
  console: a cross-site form cannot send it), 415 otherwise.

Refusals are JSON ``{"error": …}`` naming the rule, never echoing what was sent.
"""

from __future__ import annotations

import hmac
import ipaddress
import os
from collections.abc import Awaitable, Callable, Mapping
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:  # aiohttp is imported where a guard is made: checking an address needs none of it
    from aiohttp import web

TOKEN_ENV: Final = "SAR_HTTP_TOKEN"
MIN_TOKEN: Final = 16
SAME_SITE: Final = frozenset({"same-origin", "none"})  # none: typed in the address bar, a bookmark
_LOCAL_NAMES: Final = frozenset({"localhost", "localhost.localdomain"})

Handler = Callable[["web.Request"], Awaitable["web.StreamResponse"]]
Middleware = Callable[["web.Request", Handler], Awaitable["web.StreamResponse"]]
READ_ONLY: Final = frozenset({"GET", "HEAD"})


class ExposureError(ValueError):
    """An endpoint that would be reachable beyond this machine without a token, or a token too weak."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address, IPv6 with or without brackets) is this machine only."""
    host = host.strip("[]").lower()
    if host in _LOCAL_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def token_from(env: Mapping[str, str] | None = None, given: str | None = None) -> str | None:
    """The token: ``given`` (a command-line option) if any, else ``SAR_HTTP_TOKEN`` (None when both are
    unset or empty); ExposureError when too short."""
    token = (given or (os.environ if env is None else env).get(TOKEN_ENV, "")).strip()
    if not token:
        return None
    if len(token) < MIN_TOKEN:
        source = "the token" if given else TOKEN_ENV
        raise ExposureError(f"{source} is {len(token)} characters: use at least {MIN_TOKEN}")
    return token


def check_exposure(
    host: str, env: Mapping[str, str] | None = None, given: str | None = None, what: str = "--http"
) -> None:
    """ExposureError when ``what`` on ``host`` would be reachable from other machines without a token."""
    if not is_loopback(host) and token_from(env, given) is None:
        raise ExposureError(
            f"{what} on {host} is reachable from other machines: set {TOKEN_ENV} (at least {MIN_TOKEN} "
            f"characters, e.g. `sar secure init`'s http-token), or listen on 127.0.0.1"
        )


def guard(
    host: str,
    token: str | None,
    *,
    cookie: str | None = None,
    bodies: Mapping[str, frozenset[str]] | None = None,
) -> Middleware:
    """The aiohttp middleware for an endpoint listening on ``host``, asking for ``token`` if given.

    ``cookie``: the name of the cookie that may carry the token (a page's; ``/?token=`` sets it).
    ``bodies``: the content types a request that changes something may have, by path, ``"*"`` for every
    other path (none given: any)."""
    from aiohttp import web

    loopback = is_loopback(host)

    @web.middleware
    async def middleware(request: web.Request, handler: Handler) -> web.StreamResponse:
        presented = request.cookies.get(cookie) if cookie else None
        refusal = refusal_of(request.headers, loopback, token, presented)
        if refusal is None and bodies is not None and request.method not in READ_ONLY:
            allowed = bodies.get(request.path, bodies.get("*", frozenset()))
            if request.content_type not in allowed:
                refusal = 415, f"send {' or '.join(sorted(allowed))} (Content-Type)"
        if refusal is not None and refusal[0] == 401 and cookie and token is not None:
            given = request.query.get("token", "")
            opened = bool(given) and request.path == "/" and request.method in READ_ONLY
            if opened and hmac.compare_digest(given.encode(), token.encode()):
                response = web.HTTPFound("/")
                response.set_cookie(cookie, token, httponly=True, samesite="Strict")
                return response
        if refusal is not None:
            status, text = refusal
            if status == 401 and cookie:
                text = "this page needs its token: open /?token=<token> once (or send Authorization: Bearer)"
            headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
            return web.json_response({"error": text}, status=status, headers=headers)
        return await handler(request)

    return middleware


def refusal_of(
    headers: Mapping[str, str], loopback: bool, token: str | None, cookie: str | None = None
) -> tuple[int, str] | None:
    """(status, why) when a request with these headers (and this token cookie, if any) is refused, None
    when it may go on."""
    host = headers.get("Host", "")
    if loopback and not is_loopback(_hostname(host)):
        return 403, "a loopback endpoint answers only to a loopback Host (localhost, 127.0.0.1, [::1])"
    site = headers.get("Sec-Fetch-Site")
    if site is not None and site.lower() not in SAME_SITE:
        return 403, "cross-origin requests are refused (Sec-Fetch-Site)"
    origin = headers.get("Origin")
    if origin is not None and origin.lower() not in (f"http://{host}".lower(), f"https://{host}".lower()):
        return 403, "cross-origin requests are refused (Origin)"
    if token is not None:
        scheme, _, given = headers.get("Authorization", "").partition(" ")
        bearer = given.strip() if scheme.lower() == "bearer" else ""
        presented = bearer or cookie or ""
        if not hmac.compare_digest(presented.encode(), token.encode()):
            return 401, f"this endpoint needs its token: Authorization: Bearer <{TOKEN_ENV}>"
    return None


def _hostname(host_header: str) -> str:
    """The name in a Host header, without its port (``[::1]:8765`` → ``::1``)."""
    if host_header.startswith("["):
        return host_header[1:].split("]", 1)[0]
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header
