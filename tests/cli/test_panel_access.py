"""The panel's access rules: loopback by default, a token for anything else, and every
request (page, asset, websocket) checked."""

import asyncio

import httpx
import pytest

from hrca.cli.panel_access import COOKIE, TokenGuard, check_binding
from hrca.errors import InvalidInputError

TOKEN = "a-long-enough-secret-token"


async def hello(scope, receive, send):
    if scope["type"] == "websocket":
        await send({"type": "websocket.accept"})
        return
    await send({"type": "http.response.start", "status": 200, "headers": []})
    await send({"type": "http.response.body", "body": b"robot"})


def get(url, **kwargs):
    async def go():
        transport = httpx.ASGITransport(TokenGuard(hello, TOKEN))
        async with httpx.AsyncClient(transport=transport, base_url="http://panel") as client:
            return await client.get(url, **kwargs)

    return asyncio.run(go())


def test_binding_beyond_loopback_needs_a_token():
    check_binding("127.0.0.1", None)
    check_binding("localhost", None)
    check_binding("::1", None)
    with pytest.raises(InvalidInputError, match="needs --token"):
        check_binding("0.0.0.0", None)
    with pytest.raises(InvalidInputError, match="at least 16"):
        check_binding("0.0.0.0", "short")
    check_binding("192.168.1.20", TOKEN)


def test_every_request_must_carry_the_token():
    assert get("/").status_code == 401
    assert get("/?token=wrong-but-long-enough-x").status_code == 401
    assert get("/_nicegui/assets/x.js", headers={"cookie": f"{COOKIE}=nope"}).status_code == 401
    first = get(f"/?token={TOKEN}")
    assert first.status_code == 200
    assert first.text == "robot"
    assert f"{COOKIE}={TOKEN}" in first.headers["set-cookie"]
    assert get("/x", headers={"cookie": f"{COOKIE}={TOKEN}"}).status_code == 200
    assert get("/x", headers={"authorization": f"Bearer {TOKEN}"}).status_code == 200


def test_a_websocket_without_the_token_is_closed():
    sent = []

    async def go(headers, query):
        scope = {"type": "websocket", "headers": headers, "query_string": query}

        async def send(message):
            sent.append(message)

        await TokenGuard(hello, TOKEN)(scope, None, send)

    asyncio.run(go([], b""))
    assert sent == [{"type": "websocket.close", "code": 1008}]
    sent.clear()
    asyncio.run(go([(b"cookie", f"{COOKIE}={TOKEN}".encode())], b"EIO=4"))
    assert sent == [{"type": "websocket.accept"}]


def test_hrca_panel_refuses_a_network_address_without_a_token():
    from typer.testing import CliRunner

    from hrca.cli import app

    result = CliRunner().invoke(app, ["panel", "--host", "0.0.0.0"], env={"COLUMNS": "200"})
    assert result.exit_code == 1
    assert "needs --token" in result.output
