"""The VLM backend over real HTTP, against a local server answering with recorded replies."""

import base64
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from atg_maniskill.decompose.pipeline import DecompositionError, VLMConfig, decompose
from atg_maniskill.envs.spec import load_spec

REPLIES = Path(__file__).with_name("replies")
SPEC = load_spec("mouse_placement")


class Recorded(BaseHTTPRequestHandler):
    requests: list = []

    def do_POST(self):
        case = self.path.strip("/").split("/")[0]
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        Recorded.requests.append((case, self.headers.get("Authorization"), body))
        if case == "timeout":
            time.sleep(3)
        if case == "error":
            self.send_response(500)
            self.end_headers()
            return
        content = (REPLIES / f"mouse_{case}.md").read_text()
        reply = json.dumps({"choices": [{"message": {"role": "assistant", "content": content}}]}).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(reply)))
        self.end_headers()
        self.wfile.write(reply)

    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def server():
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Recorded)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()


def test_good_reply_is_accepted_end_to_end(server, source, tmp_path, monkeypatch):
    monkeypatch.setenv("ATG_VLM_API_KEY", "test-key")
    Recorded.requests.clear()
    result = decompose(SPEC, source["mouse_placement"], tmp_path, "vlm", VLMConfig(f"{server}/good/v1", "some-vlm", 10))
    assert result["backend"] == "vlm" and result["note"] is None
    code = (tmp_path / "discriminators.py").read_text()
    assert "def subtask_1_place(state):" in code and "mouse_height" in code
    assert json.loads((tmp_path / "segmentation.json").read_text())["backend"] == "vlm"
    ((case, auth, body),) = Recorded.requests
    assert auth == "Bearer test-key" and body["model"] == "some-vlm"
    text, image = body["messages"][1]["content"]
    assert SPEC.goal in text["text"] and "def subtask_0_grasp(state: dict) -> bool" in text["text"]
    assert "Pose arrays:" in text["text"] and '"mouse_pose"' in text["text"]
    png = base64.b64decode(image["image_url"]["url"].split(",", 1)[1])
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "prompt.txt").read_text() in text["text"]


@pytest.mark.parametrize(
    "case, reason",
    [
        ("hostile", "no imports"),
        ("escape", "line 1: no default arguments"),
        ("never_fires", "never fires"),
        ("malformed", "no ```python code block"),
        ("timeout", "no reply"),
        ("error", "HTTP 500"),
    ],
)
def test_bad_replies_fall_back_to_synth_or_fail_with_the_reason(server, source, tmp_path, case, reason):
    config = VLMConfig(f"{server}/{case}/v1", "some-vlm", timeout_s=1.0)
    result = decompose(SPEC, source["mouse_placement"], tmp_path / "fallback", "vlm", config)
    assert result["backend"] == "synth" and reason in result["note"]
    assert json.loads((tmp_path / "fallback" / "segmentation.json").read_text())["backend"] == "synth"
    config.fallback = False
    with pytest.raises(DecompositionError, match=reason):
        decompose(SPEC, source["mouse_placement"], tmp_path / "strict", "vlm", config)
    assert not (tmp_path / "strict").exists()
