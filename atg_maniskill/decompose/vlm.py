"""The VLM backend (``--backend vlm``): the structured prompt of paper IV-A, one scene image and the
demos' pose arrays, sent to any OpenAI-compatible chat-completions endpoint; the reply's Python
code goes through the same sandbox and validation as ``synth``'s."""

from __future__ import annotations

import base64
import json
import re
import socket
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np

from atg_maniskill.decompose.state import __doc__ as STATE_DOC
from atg_maniskill.envs.spec import TaskSpec

SYSTEM = ("You write Python subtask discriminator functions for robot demonstrations. Reply with one "
          "```python code block and nothing else that matters.")
POSE_STRIDE = 5
"""Every 5th step (4 Hz) of the pose arrays goes into the request, to keep it small."""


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
        entry = {"demo": i, "steps": [int(s["t"]) for s in steps],
                 "tcp_pose": np.round([s["tcp_pose"] for s in steps], 3).tolist(),
                 "gripper": np.round([float(s["gripper"]) for s in steps], 2).tolist()}
        for name in spec.objects:
            entry[f"{name}_pose"] = np.round([s[f"{name}_pose"] for s in steps], 3).tolist()
        out.append(entry)
    return json.dumps(out, separators=(",", ":"))


def extract_code(reply: str) -> str:
    blocks = re.findall(r"```(?:python|py)?\s*\n(.*?)```", reply, flags=re.S)
    if not blocks:
        raise VLMError("the reply has no ```python code block")
    return max(blocks, key=len)


def ask_vlm(prompt: str, image: Path, poses_json: str, url: str, model: str, api_key: str | None,
            timeout_s: float) -> str:
    """The code of the endpoint's reply; raises ``VLMError`` with the reason."""
    image_b64 = base64.b64encode(Path(image).read_bytes()).decode()
    body = {"model": model, "temperature": 0, "messages": [
        {"role": "system", "content": SYSTEM},
        {"role": "user", "content": [
            {"type": "text", "text": prompt + "\nPose arrays:\n" + poses_json},
            {"type": "image_url", "image_url": {"url": f"data:image/png;base64,{image_b64}"}},
        ]},
    ]}
    request = urllib.request.Request(url.rstrip("/") + "/chat/completions", data=json.dumps(body).encode(),
                                     headers={"Content-Type": "application/json",
                                              **({"Authorization": f"Bearer {api_key}"} if api_key else {})})
    try:
        with urllib.request.urlopen(request, timeout=timeout_s) as response:
            payload = json.loads(response.read())
    except (TimeoutError, socket.timeout):
        raise VLMError(f"no reply from {url} within {timeout_s:.0f} s") from None
    except urllib.error.HTTPError as e:
        raise VLMError(f"{url} answered HTTP {e.code}") from None
    except urllib.error.URLError as e:
        raise VLMError(f"cannot reach {url} ({e.reason})") from None
    except json.JSONDecodeError:
        raise VLMError(f"{url} sent a reply that is not JSON") from None
    try:
        content = payload["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise VLMError("the reply has no choices[0].message.content") from None
    return extract_code(content if isinstance(content, str) else json.dumps(content))
