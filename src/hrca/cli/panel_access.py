"""Who may use the operator panel: a panel moves a robot. It binds to the loopback address
unless told otherwise; bound to another address it needs a token, which every request (page,
asset, websocket) must carry: as `?token=` (the first page; a cookie is then set), the cookie,
or an ``Authorization: Bearer`` header. A pure ASGI guard, so that websockets are checked as
much as pages."""

from __future__ import annotations

import hmac
import ipaddress
from collections.abc import Awaitable, Callable, MutableMapping
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qs

from hrca.errors import InvalidInputError

COOKIE = "hrca_panel_token"
#: The shortest token accepted (characters).
MIN_TOKEN = 16

Scope = MutableMapping[str, Any]
ASGIApp = Callable[[Scope, Callable, Callable], Awaitable[None]]


def is_loopback(host: str) -> bool:
    """Whether `host` is a loopback address (or ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_binding(host: str, token: str | None) -> None:
    """Refuse to serve on a non-loopback `host` without a token of `MIN_TOKEN` characters.

    Raises
    ------
    InvalidInputError
        If the binding would let anyone on the network move the robot.
    """
    if token is not None and len(token) < MIN_TOKEN:
        raise InvalidInputError(f"the panel's token must have at least {MIN_TOKEN} characters")
    if not is_loopback(host) and token is None:
        raise InvalidInputError(
            f"the panel moves a robot: serving on {host} needs --token (or HRCA_PANEL_TOKEN); "
            "without one it binds to 127.0.0.1 only"
        )


def request_token(scope: Scope) -> str | None:
    """The token a request carries (query, cookie or bearer header), or None."""
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    if "token" in query:
        return query["token"][0]
    headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
    if headers.get("authorization", "").startswith("Bearer "):
        return headers["authorization"][len("Bearer ") :]
    cookie = SimpleCookie(headers.get("cookie", ""))
    return cookie[COOKIE].value if COOKIE in cookie else None


class TokenGuard:
    """ASGI middleware: every HTTP request and websocket of `app` must carry `token`.

    A page requested with a good ``?token=`` gets the cookie, so its assets and websocket
    carry it too. Anything else gets 401 (a websocket is closed with 1008).
    """

    def __init__(self, app: ASGIApp, token: str) -> None:
        self.app, self.token = app, token

    def _allowed(self, scope: Scope) -> bool:
        given = request_token(scope)
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())

    async def __call__(self, scope: Scope, receive: Callable, send: Callable) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        if not self._allowed(scope):
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008})
                return
            await send(
                {
                    "type": "http.response.start",
                    "status": 401,
                    "headers": [(b"content-type", b"text/plain; charset=utf-8")],
                }
            )
            await send({"type": "http.response.body", "body": b"a token is required"})
            return

        async def send_with_cookie(message: MutableMapping[str, Any]) -> None:
            if message["type"] == "http.response.start":
                cookie = f"{COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/"
                message["headers"] = [*message.get("headers", []), (b"set-cookie", cookie.encode())]
            await send(message)

        await self.app(scope, receive, send_with_cookie)
