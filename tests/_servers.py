"""HTTP servers on 127.0.0.1, started and stopped by the tests: a tiny hub and a file server that can drop."""

from __future__ import annotations

import hashlib
import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlparse

COMMIT = "0123456789abcdef0123456789abcdef01234567"


@contextmanager
def serve(handler: type[BaseHTTPRequestHandler]) -> Iterator[str]:
    """Run ``handler`` on a free port of 127.0.0.1 in a thread; yields the base address."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_port}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


def hub_handler(repo_id: str, root: Path, requested: list[str]) -> type[BaseHTTPRequestHandler]:
    """The two hub routes ``snapshot_download`` uses: the revision's file list, and ``resolve`` for each file."""
    files = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())

    class Hub(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

        def do_HEAD(self) -> None:
            self.do_GET(body=False)

        def do_GET(self, body: bool = True) -> None:
            path = unquote(urlparse(self.path).path)
            if path.startswith(f"/api/datasets/{repo_id}/revision/"):
                data = json.dumps({"id": repo_id, "sha": COMMIT, "siblings": [{"rfilename": f} for f in files]}).encode()
                return self._send(data, body, "application/json")
            prefix = f"/datasets/{repo_id}/resolve/"
            if path.startswith(prefix):
                name = path[len(prefix):].split("/", 1)[1]
                if name in files:
                    if body:
                        requested.append(name)
                    return self._send((root / name).read_bytes(), body)
            self.send_error(404)

        def _send(self, data: bytes, body: bool, kind: str = "application/octet-stream") -> None:
            self.send_response(200)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(data)))
            self.send_header("ETag", f'"{hashlib.sha256(data).hexdigest()}"')
            self.send_header("X-Repo-Commit", COMMIT)
            self.end_headers()
            if body:
                self.wfile.write(data)

    return Hub


def file_handler(data: bytes, drop_first_at: int | None, ranges: list[str]) -> type[BaseHTTPRequestHandler]:
    """Serves ``data`` at any path, honouring ``Range``; the first response is cut after ``drop_first_at`` bytes."""
    state = {"dropped": drop_first_at is None}

    class Files(BaseHTTPRequestHandler):
        def log_message(self, *args) -> None:
            pass

        def do_GET(self) -> None:
            start = 0
            if header := self.headers.get("Range"):
                ranges.append(header)
                start = int(header.removeprefix("bytes=").split("-")[0])
            if start >= len(data):
                self.send_error(416)
                return
            self.send_response(206 if start else 200)
            self.send_header("Content-Length", str(len(data) - start))
            if start:
                self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
            self.end_headers()
            if not state["dropped"]:
                state["dropped"] = True
                self.wfile.write(data[start:drop_first_at])
                self.wfile.flush()
                self.close_connection = True
                return
            self.wfile.write(data[start:])

    return Files
