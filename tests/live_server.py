"""The web app under uvicorn on a free local port, in a background thread (real HTTP)."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import uvicorn

from swarmgpt.web.app import create_app


class LiveServer:
    """``with LiveServer(library) as server: ... server.url ...``; ``server.app`` is the app."""

    def __init__(self, library: Path, **options):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            self.port = probe.getsockname()[1]
        self.app = create_app(library, **options)
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    def __enter__(self) -> "LiveServer":
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            assert time.monotonic() < deadline, "server did not start"
            time.sleep(0.05)
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=30)
