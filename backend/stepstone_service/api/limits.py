"""The API's caps and guards as pure ASGI middlewares, answering in the one error shape
(errors.py) before any route, dependency or token check runs.

* `AllowedHosts`: Starlette's TrustedHostMiddleware (a Host header not in
  STEPSTONE_ALLOWED_HOSTS is a 400: DNS rebinding).
* `JsonOnly`: a POST must say `Content-Type: application/json`, even with an empty body (415
  otherwise): a cross-site form or a no-cors fetch cannot send that without a CORS preflight,
  which this API never grants, so another site cannot cancel or resume a job even with no token.
* `BodyLimit`: the body is counted as it arrives, whatever Content-Length says (a chunked body
  has none); past STEPSTONE_MAX_BODY_BYTES it is a 413 and the rest is never read.
* `StreamLimit`: SSE streams open at once, at most STEPSTONE_MAX_STREAMS; the next is a 503
  with Retry-After.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from starlette.datastructures import Headers
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from stepstone_service.api.errors import error_response


def _host_pattern(host: str) -> str:
    """An IPv6 literal as a Host header carries it ("::1" is "[::1]")."""
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


class AllowedHosts(TrustedHostMiddleware):
    """TrustedHostMiddleware whose refusal is the API's JSON 400 instead of plain text."""

    _PASSED = "stepstone.host_allowed"

    def __init__(self, app: ASGIApp, allowed_hosts: Sequence[str]):
        self.inner = app
        super().__init__(self._passed, allowed_hosts=[_host_pattern(h) for h in allowed_hosts], www_redirect=False)

    async def _passed(self, scope: Scope, receive: Receive, send: Send) -> None:
        scope[self._PASSED] = True
        await self.inner(scope, receive, send)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.allow_any:
            await self.inner(scope, receive, send)
            return

        async def through(message: Message) -> None:
            if scope.get(self._PASSED):
                await send(message)  # the app's own answer; Starlette's plain-text refusal is dropped

        await super().__call__(scope, receive, through)
        if not scope.get(self._PASSED):
            host = Headers(scope=scope).get("host", "")
            await error_response(400, "invalid_host", f"this server does not answer for the host {host[:100]!r} "
                                 "(STEPSTONE_ALLOWED_HOSTS)", ("header", "host"))(scope, receive, send)


class JsonOnly:
    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] == "POST":
            media = Headers(scope=scope).get("content-type", "").split(";")[0].strip().lower()
            if media != "application/json":
                await error_response(415, "unsupported_media_type",
                                     "a POST must be sent with Content-Type: application/json, even with an empty body",
                                     ("header", "content-type"))(scope, receive, send)
                return
        await self.app(scope, receive, send)


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int):
        self.app, self.max_bytes = app, int(max_bytes)

    def _too_large(self):
        return error_response(413, "too_large", f"the request body is over {self.max_bytes} bytes", ("body",))

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = Headers(scope=scope).get("content-length")
        if length is not None and (not length.strip().isdigit() or int(length) > self.max_bytes):
            await self._too_large()(scope, receive, send)
            return
        # read the body here, counting, so no route ever holds more than the cap of it
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            body = message.get("body", b"")
            size += len(body)
            if size > self.max_bytes:
                await self._too_large()(scope, receive, send)
                return
            chunks.append(body)
            if not message.get("more_body", False):
                break
        pending: list[Message] = [{"type": "http.request", "body": b"".join(chunks), "more_body": False}]

        async def replay() -> Message:
            return pending.pop() if pending else await receive()

        await self.app(scope, replay, send)


class StreamLimit:
    STREAM = re.compile(r"^/api/(jobs|experiments)/[^/]+/events/?$")

    def __init__(self, app: ASGIApp, max_streams: int, retry_after_s: int):
        self.app, self.max_streams, self.retry_after_s = app, int(max_streams), int(retry_after_s)
        self.open = 0  # one event loop: no lock needed

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "GET" or not self.STREAM.match(scope["path"]):
            await self.app(scope, receive, send)
            return
        if self.open >= self.max_streams:
            await error_response(503, "busy", f"{self.open} event streams are open, the server's cap "
                                 f"(STEPSTONE_MAX_STREAMS); try again in {self.retry_after_s} s", (),
                                 {"Retry-After": str(self.retry_after_s)})(scope, receive, send)
            return
        self.open += 1
        try:
            await self.app(scope, receive, send)
        finally:
            self.open -= 1
