"""A local OpenAI-compatible chat server (a thread on 127.0.0.1:0) for the LLM-method tests."""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

Answer = Callable[[str], str]


class _Handler(BaseHTTPRequestHandler):
    """Answers /chat/completions with `server.answer(prompt)`; records every request body."""

    def do_POST(self) -> None:  # noqa: N802 - http.server API
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        self.server.requests.append({"path": self.path, "body": body,  # type: ignore[attr-defined]
                                     "auth": self.headers.get("Authorization")})
        content = self.server.answer(body["messages"][-1]["content"])  # type: ignore[attr-defined]
        payload = json.dumps({"choices": [{"message": {"role": "assistant", "content": content}}]})
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.end_headers()
        self.wfile.write(payload.encode())

    def log_message(self, *args: object) -> None:
        """Keep test output quiet."""


@contextmanager
def serving(answer: Answer) -> Iterator[ThreadingHTTPServer]:
    """A running server answering with `answer` (reassignable as `.answer`), `.requests` kept."""
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    httpd.requests = []  # type: ignore[attr-defined]
    httpd.answer = answer  # type: ignore[attr-defined]
    thread = threading.Thread(target=httpd.serve_forever, args=(0.02,), daemon=True)
    thread.start()
    try:
        yield httpd
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join()


def base_url(httpd: ThreadingHTTPServer) -> str:
    """The server's OpenAI-style base URL."""
    host, port = httpd.server_address[:2]
    return f"http://{host}:{port}/v1"


def shape_of(prompt: str) -> dict[str, dict[str, str]]:
    """The JSON shape a prompt asks for (what a compliant model fills in)."""
    shape = prompt.split("Return STRICT JSON only with this shape:\n", 1)[1]
    return json.loads(shape)


def answer_with(choose: Callable[[str, str], str]) -> Answer:
    """A model that fills every asked key with `choose(agent, key)`."""

    def answer(prompt: str) -> str:
        shape = shape_of(prompt)
        return json.dumps({a: {k: choose(a, k) for k in keys} for a, keys in shape.items()})

    return answer
