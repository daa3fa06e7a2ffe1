"""The VLM backend (``--backend vlm``): the structured prompt of paper IV-A, one scene image and the
demos' pose arrays, sent to any OpenAI-compatible chat-completions endpoint; the reply's Python
code goes through the same sandbox and validation as ``synth``'s."""

from __future__ import annotations

import base64
import http.client
import json
import re
import socket
import threading
import time
import urllib.parse
from pathlib import Path

import numpy as np

from atg_maniskill.decompose.state import __doc__ as STATE_DOC
from atg_maniskill.envs.spec import TaskSpec

SYSTEM = (
    "You write Python subtask discriminator functions for robot demonstrations. Reply with one "
    "```python code block and nothing else that matters."
)
POSE_STRIDE = 5
"""Every 5th step (4 Hz) of the pose arrays goes into the request, to keep it small."""
MAX_REPLY_BYTES = 8 * 2**20
"""The largest reply read (a discriminator reply is a few kB; the code itself is capped at 20 000 chars)."""
MAX_REDIRECTS = 3
CHUNK_BYTES = 64 * 1024


class VLMError(RuntimeError):
    """The endpoint failed or its reply held no usable code."""


def build_prompt(spec: TaskSpec, num_demos: int) -> str:
    objects = "\n".join(f"- {name}: {o.description}" for name, o in spec.objects.items())
    segments = "\n".join(f"{k + 1}. {s.name}({s.object})" for k, s in enumerate(spec.subtasks))
    signatures = "\n".join(f"def subtask_{k}_{s.name}(state: dict) -> bool" for k, s in enumerate(spec.subtasks))
    return f"""Task: {spec.goal}

{spec.prompt.strip()}

Objects:
{objects}

The demonstrations consist of {len(spec.subtasks)} object-centric segments, in this order:
{segments}

Inputs: one RGB image of the scene before the robot moves (attached), and for each of the {num_demos}
demonstrations the end-effector poses, gripper commands and task-object poses over all time steps
(attached as JSON, every {POSE_STRIDE}th step; poses are x, y, z, qw, qx, qy, qz in the world frame, metres).

Write one Python function per segment, in this order, that returns True once that segment's goal is
achieved in a state and False before:
{signatures}

Each function receives a state dict:
{STATE_DOC.strip()}

Use only NumPy through the name `np` (already imported; no import statements), plain Python
arithmetic and comparisons, and helper functions you define. No file, network or attribute tricks.
"""


def pose_arrays(demos: list[list[dict]], spec: TaskSpec) -> str:
    out = []
    for i, d in enumerate(demos):
        steps = d[::POSE_STRIDE]
        entry = {
            "demo": i,
            "steps": [int(s["t"]) for s in steps],
            "tcp_pose": np.round([s["tcp_pose"] for s in steps], 3).tolist(),
            "gripper": np.round([float(s["gripper"]) for s in steps], 2).tolist(),
        }
        for name in spec.objects:
            entry[f"{name}_pose"] = np.round([s[f"{name}_pose"] for s in steps], 3).tolist()
        out.append(entry)
    return json.dumps(out, separators=(",", ":"))


def extract_code(reply: str) -> str:
    blocks = re.findall(r"```(?:python|py)?\s*\n(.*?)```", reply, flags=re.S)
    if not blocks:
        raise VLMError("the reply has no ```python code block")
    return max(blocks, key=len)


def ask_vlm(
    prompt: str, image: Path, poses_json: str, url: str, model: str, api_key: str | None, timeout_s: float
) -> str:
    """The code of the endpoint's reply; raises ``VLMError`` with the reason.

    ``timeout_s`` is one deadline for the whole exchange, however slowly the server sends. Only
    method-preserving redirects (307/308) to the same origin are followed, so the key never goes
    to another host; replies over ``MAX_REPLY_BYTES`` are refused unread."""
    image_b64 = base64.b64encode(Path(image).read_bytes()).decode()
    body = {
        "model": model,
        "temperature": 0,
        "messages": [
            {"role": "system", "content": SYSTEM},
            {
                "role": "user",
                "content": [
                    {"type": "text", "text": prompt + "\nPose arrays:\n" + poses_json},
                    {"type": "image_url", "image_url": {"url": f"data:image/png;base64,{image_b64}"}},
                ],
            },
        ],
    }
    headers = {"Content-Type": "application/json", **({"Authorization": f"Bearer {api_key}"} if api_key else {})}
    deadline = time.monotonic() + timeout_s
    try:
        raw = _post(url.rstrip("/") + "/chat/completions", json.dumps(body).encode(), headers, deadline)
    except TimeoutError:
        raise VLMError(f"no reply from {url} within {timeout_s:.0f} s") from None
    except http.client.IncompleteRead as e:
        raise VLMError(
            f"{url} sent a reply cut short ({len(e.partial)} bytes of {len(e.partial) + (e.expected or 0)})"
        ) from None
    except (http.client.HTTPException, OSError) as e:
        raise VLMError(f"cannot reach {url} ({type(e).__name__}: {e})") from None
    try:
        payload = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise VLMError(f"{url} sent a reply that is not JSON") from None
    except RecursionError:
        raise VLMError(f"{url} sent JSON nested too deeply to read") from None
    try:
        content = payload["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise VLMError("the reply has no choices[0].message.content") from None
    if not isinstance(content, str):
        raise VLMError("the reply's choices[0].message.content is not text")
    return extract_code(content)


def _post(url: str, data: bytes, headers: dict[str, str], deadline: float) -> bytes:
    """POST ``data``; the reply's body, read before ``deadline`` (``TimeoutError`` past it)."""
    origin = None
    for _ in range(MAX_REDIRECTS + 1):
        parts = urllib.parse.urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise VLMError(f"{url}: not an http(s) URL")
        here = (parts.scheme, parts.hostname, parts.port)
        origin = origin or here
        if here != origin:
            raise VLMError(
                f"the endpoint redirected to another origin ({parts.scheme}://{parts.netloc}); "
                "not followed, so the API key stays with the endpoint you named"
            )
        kind = http.client.HTTPSConnection if parts.scheme == "https" else http.client.HTTPConnection
        connection = kind(parts.hostname, parts.port, timeout=_remaining(deadline))
        connection.connect()
        # A server that sends a byte now and then resets every socket timeout: at the deadline the
        # socket is shut down, which ends whatever read is waiting.
        expired = threading.Event()
        sock = connection.sock  # the response takes it over from the connection
        guard = threading.Timer(_remaining(deadline), _expire, (sock, expired))
        guard.start()
        try:
            path = parts.path + (f"?{parts.query}" if parts.query else "")
            connection.request("POST", path or "/", body=data, headers=headers)
            response = connection.getresponse()
            if response.status in (307, 308) and response.getheader("Location"):
                url = urllib.parse.urljoin(url, response.getheader("Location"))
                continue
            if response.status in (301, 302, 303):
                raise VLMError(
                    f"the endpoint answered HTTP {response.status} (a redirect that would drop the request "
                    "body); use the URL it names"
                )
            if response.status != 200:
                raise VLMError(f"{url} answered HTTP {response.status}")
            return _read_body(response, sock, deadline)
        except (http.client.HTTPException, OSError):
            if expired.is_set():
                raise TimeoutError("deadline passed") from None
            raise
        finally:
            guard.cancel()
            connection.close()
    raise VLMError(f"the endpoint redirected more than {MAX_REDIRECTS} times")


def _read_body(response: http.client.HTTPResponse, sock: socket.socket, deadline: float) -> bytes:
    header = response.getheader("Content-Length") or ""
    declared = int(header) if header.isdigit() else None
    if declared is not None and declared > MAX_REPLY_BYTES:
        raise VLMError(
            f"the reply is {declared / 2**20:.0f} MiB, more than the {MAX_REPLY_BYTES / 2**20:.0f} MiB a reply may be"
        )
    chunks, size = [], 0
    while True:
        sock.settimeout(_remaining(deadline))
        chunk = response.read1(CHUNK_BYTES)
        if not chunk:
            break
        size += len(chunk)
        if size > MAX_REPLY_BYTES:
            raise VLMError(f"the reply is more than the {MAX_REPLY_BYTES / 2**20:.0f} MiB a reply may be")
        chunks.append(chunk)
    _remaining(deadline)  # a shut-down socket also ends in EOF: past the deadline, that is a timeout
    if declared is not None and size < declared:
        raise http.client.IncompleteRead(b"".join(chunks), declared - size)
    return b"".join(chunks)


def _expire(sock: socket.socket, expired: threading.Event) -> None:
    expired.set()
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass


def _remaining(deadline: float) -> float:
    left = deadline - time.monotonic()
    if left <= 0:
        raise TimeoutError("deadline passed")
    return left
