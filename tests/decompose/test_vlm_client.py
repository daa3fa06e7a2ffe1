"""The VLM client against a hostile endpoint: a local raw-socket server that the tests start and stop,
misbehaving one way per path (slow drip, redirect, oversized, nested, short body)."""

from __future__ import annotations

import json
import socket
import threading
import time

import pytest

from atg_maniskill.decompose import vlm
from atg_maniskill.decompose.pipeline import VLMConfig, decompose
from atg_maniskill.decompose.vlm import VLMError, ask_vlm
from atg_maniskill.envs.spec import load_spec

GOOD = json.dumps({"choices": [{"message": {"content": "```python\ndef f(state):\n    return True\n```"}}]}).encode()


class Endpoint:
    """A one-thread HTTP server speaking just enough HTTP to misbehave; records what it received."""

    def __init__(self):
        self.listener = socket.socket()
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(8)
        self.port = self.listener.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self.requests: list[tuple[str, dict[str, str]]] = []
        self.redirect_to = ""
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        self.listener.settimeout(0.1)
        while not self.stop.is_set():
            try:
                conn, _ = self.listener.accept()
            except TimeoutError:
                continue
            threading.Thread(target=self._answer, args=(conn,), daemon=True).start()

    def _answer(self, conn: socket.socket):
        with conn:
            data = b""
            while b"\r\n\r\n" not in data:
                data += conn.recv(65536)
            head, rest = data.split(b"\r\n\r\n", 1)
            lines = head.decode().split("\r\n")
            path = lines[0].split()[1]
            headers = {k.lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:])}
            while len(rest) < int(headers.get("content-length", 0)):
                rest += conn.recv(65536)
            self.requests.append((path, headers))
            case = path.strip("/").split("/")[0]
            try:
                getattr(self, f"case_{case}")(conn)
            except OSError:
                pass  # the client hung up, as it should

    def send(self, conn, status: str, body: bytes, extra: str = "", length: int | None = None):
        length = len(body) if length is None else length
        conn.sendall(
            f"HTTP/1.1 {status}\r\nContent-Type: application/json\r\nContent-Length: {length}\r\n{extra}"
            "Connection: close\r\n\r\n".encode()
            + body
        )

    def case_good(self, conn):
        self.send(conn, "200 OK", GOOD)

    def case_drip(self, conn):  # a byte every 0.5 s, forever
        conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 1000000\r\n\r\n")
        while not self.stop.is_set():
            conn.sendall(b" ")
            time.sleep(0.5)

    def case_headerdrip(self, conn):  # headers that never end
        conn.sendall(b"HTTP/1.1 200 OK\r\n")
        while not self.stop.is_set():
            conn.sendall(b"X")
            time.sleep(0.5)

    def case_redirect(self, conn):
        self.send(conn, "307 Temporary Redirect", b"", extra=f"Location: {self.redirect_to}\r\n")

    def case_samehost(self, conn):
        self.send(conn, "308 Permanent Redirect", b"", extra=f"Location: {self.url}/good/v1/chat/completions\r\n")

    def case_moved(self, conn):
        self.send(conn, "302 Found", b"", extra=f"Location: {self.url}/good/v1/chat/completions\r\n")

    def case_huge(self, conn):  # declares 400 MB
        self.send(conn, "200 OK", b"{" * 1000, length=400 * 10**6)

    def case_endless(self, conn):  # no length, more than the cap
        conn.sendall(b"HTTP/1.1 200 OK\r\nConnection: close\r\n\r\n")
        block = b" " * 65536
        for _ in range(vlm.MAX_REPLY_BYTES // len(block) + 2):
            conn.sendall(block)

    def case_nested(self, conn):
        self.send(conn, "200 OK", b"[" * 200_000 + b"]" * 200_000)

    def case_short(self, conn):
        self.send(conn, "200 OK", GOOD[:20], length=len(GOOD))

    def close(self):
        self.stop.set()
        self.thread.join(timeout=2)
        self.listener.close()


@pytest.fixture
def endpoint():
    servers = [Endpoint(), Endpoint()]
    yield servers
    for s in servers:
        s.close()


@pytest.fixture
def image(tmp_path):
    path = tmp_path / "scene.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n")
    return path


def ask(url: str, image, timeout_s: float = 10.0, key: str | None = "secret-key") -> str:
    return ask_vlm("prompt", image, "[]", url, "model", key, timeout_s)


def test_a_good_reply_and_a_same_origin_redirect_are_read(endpoint, image):
    server, _ = endpoint
    assert "def f(state)" in ask(f"{server.url}/good/v1", image)
    assert "def f(state)" in ask(f"{server.url}/samehost/v1", image)
    assert [h.get("authorization") for _, h in server.requests] == ["Bearer secret-key"] * 3


@pytest.mark.parametrize("case", ["drip", "headerdrip"])
def test_one_deadline_holds_however_slowly_the_server_sends(endpoint, image, case):
    server, _ = endpoint
    start = time.monotonic()
    with pytest.raises(VLMError, match="no reply from .* within 2 s"):
        ask(f"{server.url}/{case}/v1", image, timeout_s=2.0)
    assert time.monotonic() - start < 3.0


def test_a_redirect_to_another_origin_is_not_followed_and_gets_no_key(endpoint, image):
    server, other = endpoint
    server.redirect_to = f"{other.url}/good/v1/chat/completions"
    with pytest.raises(VLMError, match="redirected to another origin"):
        ask(f"{server.url}/redirect/v1", image)
    assert other.requests == []


def test_a_body_dropping_redirect_is_refused(endpoint, image):
    server, _ = endpoint
    with pytest.raises(VLMError, match="HTTP 302"):
        ask(f"{server.url}/moved/v1", image)


@pytest.mark.parametrize(
    "case, message",
    [
        ("huge", "400 MiB|381 MiB, more than the 8 MiB"),
        ("endless", "more than the 8 MiB"),
        ("nested", "nested too deeply"),
        ("short", "cut short"),
    ],
)
def test_oversized_nested_and_short_replies_are_one_error(endpoint, image, case, message):
    server, _ = endpoint
    with pytest.raises(VLMError, match=message):
        ask(f"{server.url}/{case}/v1", image)


def test_a_short_body_falls_back_to_synth(endpoint, source, tmp_path):
    server, _ = endpoint
    spec = load_spec("mouse_placement")
    result = decompose(spec, source["mouse_placement"], tmp_path, "vlm", VLMConfig(f"{server.url}/short/v1", "m", 5))
    assert result["backend"] == "synth" and "cut short" in result["note"]
