"""Security headers on every response, added by one ASGI middleware. It wraps the whole
stack, Starlette's ServerErrorMiddleware included (`app.MarkerflowApp`; `add_middleware`
would put it inside that one), so the input policy's refusals and an unhandled exception's
500 carry them too.

- `X-Content-Type-Options: nosniff`, `Referrer-Policy: no-referrer`, `X-Frame-Options: DENY`.
- A `Content-Security-Policy`: API responses (JSON, files) may run nothing and be framed by
  nobody; pages that set their own (the dashboard, /docs) keep theirs.
- `Cache-Control: no-store` on every `/api/` response: tokens (`POST /auth/tokens`, new
  users), private data and downloads must not stay in a browser's or proxy's cache.
"""

from __future__ import annotations

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

API_CSP = "default-src 'none'; frame-ancestors 'none'"
PAGE_CSP = "frame-ancestors 'none'; object-src 'none'; base-uri 'none'"
ALWAYS = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
}


class SecurityHeaders:
    def __init__(self, app: ASGIApp, *, api_prefix: str) -> None:
        self.app = app
        self.api_prefix = api_prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope.get("path", "")
        api = path == self.api_prefix or path.startswith(self.api_prefix + "/")

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in ALWAYS.items():
                    headers[name] = value
                if api:
                    headers["Content-Security-Policy"] = API_CSP
                    headers["Cache-Control"] = "no-store"
                elif "content-security-policy" not in headers:
                    headers["Content-Security-Policy"] = PAGE_CSP
            await send(message)

        await self.app(scope, receive, send_with_headers)
