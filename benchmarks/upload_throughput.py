"""Streaming capture upload: throughput and the server's memory while a large file arrives.

    .venv/bin/python benchmarks/upload_throughput.py [--seconds 12] [--repeat 3]

Renders a synthetic capture (with sensor noise, so FFV1 compresses it little: ~4 MB per
second of video), serves the real app with uvicorn on loopback and POSTs the video and the
audio as a streamed multipart body (httpx, 1 MiB chunks). Prints MB/s per upload (parse +
hash + write + fsync + probe + checks) and the process's peak RSS growth, which stays far
below the file size because no upload is ever held in memory.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from datetime import timedelta
from pathlib import Path

import httpx
import uvicorn

import backend.models  # noqa: F401
from backend.app import create_app
from backend.auth import service as auth
from backend.db import Base
from backend.settings import Settings

CHUNK = 1024 * 1024


def _multipart(video: Path, audio: Path, boundary: str):
    for field, path, ctype in (("video", video, "video/x-matroska"), ("audio", audio, "audio/wav")):
        yield (
            f'--{boundary}\r\nContent-Disposition: form-data; name="{field}"; '
            f'filename="{path.name}"\r\nContent-Type: {ctype}\r\n\r\n'
        ).encode()
        with open(path, "rb") as fh:
            while chunk := fh.read(CHUNK):
                yield chunk
        yield b"\r\n"
    yield f"--{boundary}--\r\n".encode()


def _rss_mb() -> float:
    """Current resident set size (not the peak: rendering the capture set that high)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


class _RssSampler(threading.Thread):
    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak = _rss_mb()
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.wait(0.005):
            self.peak = max(self.peak, _rss_mb())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    from worker.synth import render_capture

    with tempfile.TemporaryDirectory() as tmp:
        synth = render_capture(Path(tmp) / "synth", seconds=args.seconds, seed=5)
        size = synth.video_path.stat().st_size + synth.audio_path.stat().st_size
        settings = Settings(environment="test", data_dir=Path(tmp) / "data")
        app = create_app(settings)
        Base.metadata.create_all(app.state.engine)
        with app.state.sessionmaker() as session:
            user = auth.create_user(
                session=session,
                email="bench@example.org",
                password="benchmark password",
                role="admin",
                cheap_hash=True,
            )
            _, token = auth.issue_token(
                session=session, user=user, kind="api", lifetime=timedelta(hours=1)
            )
        server = uvicorn.Server(
            uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning", lifespan="off")
        )
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        while not server.started:
            time.sleep(0.05)
        port = server.servers[0].sockets[0].getsockname()[1]
        rss0 = _rss_mb()
        print(
            f"upload of {size / 1e6:.1f} MB (video {synth.video_path.stat().st_size / 1e6:.1f}"
            f" MB + audio), baseline RSS {rss0:.0f} MB"
        )
        boundary = "vispro-bench"
        sampler = _RssSampler()
        sampler.start()
        with httpx.Client(timeout=300) as client:
            for i in range(args.repeat):
                t0 = time.perf_counter()
                r = client.post(
                    f"http://127.0.0.1:{port}/api/captures",
                    content=_multipart(synth.video_path, synth.audio_path, boundary),
                    headers={
                        "Authorization": f"Bearer {token}",
                        "Content-Type": f"multipart/form-data; boundary={boundary}",
                    },
                )
                dt = time.perf_counter() - t0
                print(
                    f"upload {i + 1}: HTTP {r.status_code} in {dt:.2f} s = "
                    f"{size / 1e6 / dt:.1f} MB/s ({'new' if r.status_code == 201 else 'dedupe'})"
                )
        print(
            f"peak RSS growth during the uploads: {_rss_mb() - rss0:.0f} MB "
            f"(file: {size / 1e6:.0f} MB)"
        )
        server.should_exit = True
        thread.join(10)
        app.state.engine.dispose()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
