"""A small keep-alive HTTP/1.1 client on asyncio streams, for the load generator.

httpx spends about 4 ms of CPU per request on this (2-core, shared) machine, so 500
simulated participants measured the client, not the server. This client does only what
the participant protocol needs: GET and POST with a JSON body, Content-Length or chunked
responses, a pool of persistent connections bounded in number; about ten times cheaper.
Loopback targets only (the caller checks).
"""

from __future__ import annotations

import asyncio
import json as jsonlib
from dataclasses import dataclass


class HttpError(Exception):
    """The connection failed or closed before a whole response arrived."""


@dataclass
class Response:
    status_code: int
    headers: dict[str, str]
    content: bytes

    def json(self):
        return jsonlib.loads(self.content)

    @property
    def text(self) -> str:
        return self.content.decode("utf-8", "replace")


class _Conn:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    def close(self) -> None:
        self.writer.close()


class HttpPool:
    """``await pool.request(method, path, json=...)`` over at most ``max_connections``."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        max_connections: int = 100,
        timeout_s: float = 30.0,
        headers: dict[str, str] | None = None,
    ) -> None:
        self.host, self.port = host, port
        self.timeout_s = timeout_s
        self._idle: list[_Conn] = []
        self._slots = asyncio.Semaphore(max_connections)
        self._extra = "".join(f"{k}: {v}\r\n" for k, v in (headers or {}).items())

    async def request(self, method: str, path: str, *, json=None) -> Response:
        async with self._slots:
            conn = self._idle.pop() if self._idle else None
            if conn is not None:
                try:
                    return await self._on(conn, method, path, json)
                except HttpError:
                    pass  # the server closed this idle connection: once more on a fresh one
            return await self._on(None, method, path, json)

    async def _on(self, conn: _Conn | None, method: str, path: str, json) -> Response:
        try:
            if conn is None:
                conn = _Conn(
                    *await asyncio.wait_for(
                        asyncio.open_connection(self.host, self.port), self.timeout_s
                    )
                )
            resp, keep = await asyncio.wait_for(
                self._exchange(conn, method, path, json), self.timeout_s
            )
        except (TimeoutError, OSError, asyncio.IncompleteReadError, HttpError, ValueError) as exc:
            if conn is not None:
                conn.close()
            raise HttpError(f"{type(exc).__name__}: {exc}") from exc
        if keep:
            self._idle.append(conn)
        else:
            conn.close()
        return resp

    async def _exchange(self, conn: _Conn, method: str, path: str, json) -> tuple[Response, bool]:
        body = b"" if json is None else jsonlib.dumps(json).encode()
        head = (
            f"{method} {path} HTTP/1.1\r\nHost: {self.host}:{self.port}\r\n{self._extra}"
            f"Content-Length: {len(body)}\r\n"
        )
        if json is not None:
            head += "Content-Type: application/json\r\n"
        conn.writer.write(head.encode() + b"\r\n" + body)
        await conn.writer.drain()
        raw = await conn.reader.readuntil(b"\r\n\r\n")
        lines = raw.decode("latin-1").split("\r\n")
        parts = lines[0].split(" ", 2)
        if len(parts) < 2 or not parts[0].startswith("HTTP/1."):
            raise HttpError(f"not an HTTP response: {lines[0]!r}")
        status = int(parts[1])
        headers = {}
        for line in lines[1:]:
            if line:
                k, _, v = line.partition(":")
                headers[k.strip().lower()] = v.strip()
        if headers.get("transfer-encoding", "").lower() == "chunked":
            chunks = []
            while True:
                size = int((await conn.reader.readuntil(b"\r\n")).split(b";")[0], 16)
                if size == 0:
                    await conn.reader.readuntil(b"\r\n")
                    break
                chunks.append(await conn.reader.readexactly(size))
                await conn.reader.readexactly(2)
            content = b"".join(chunks)
        else:
            content = await conn.reader.readexactly(int(headers.get("content-length", "0")))
        keep = headers.get("connection", "").lower() != "close"
        return Response(status, headers, content), keep

    async def aclose(self) -> None:
        for conn in self._idle:
            conn.close()
        self._idle.clear()
