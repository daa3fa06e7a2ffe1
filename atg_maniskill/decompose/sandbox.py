"""The sandbox for generated discriminator code (from a VLM or from ``synth``): two walls that
each hold alone.

1. ``allow_list.check_source``: the code's syntax tree may use only what discriminators need;
   nothing in it can reach a module object. A rejection names the line and the rule.
2. ``os_wall``: accepted code runs in a worker process inside bubblewrap namespaces, as nobody,
   under a seccomp filter, with a memory cap, a per-call time limit and a watchdog that kills it.
   A machine that cannot build this wall is refused, never bypassed.
"""

from __future__ import annotations

import json
import selectors
import subprocess
from pathlib import Path

import numpy as np

from atg_maniskill.decompose.allow_list import BUILTINS, SandboxError, function_names
from atg_maniskill.decompose.os_wall import WallUnavailable, walled_command

CALL_TIMEOUT_S = 0.5
"""Limit for one discriminator call on one state (s)."""
WATCHDOG_S = 30.0
"""Limit for one batch request; past it the worker is killed (e.g. stuck inside a NumPy call)."""
MEMORY_LIMIT_BYTES = 1 << 30


class Sandbox:
    """Runs checked discriminator code in a worker process. Use as a context manager.

    ``evaluate(states)`` takes a list of state dicts (name -> array) and returns, for each state,
    each named function's boolean result: (T, K), K = len(functions), in the given order.
    """

    def __init__(self, code: str, functions: list[str], call_timeout_s: float = CALL_TIMEOUT_S):
        defined = function_names(code)
        missing = [f for f in functions if f not in defined]
        if missing:
            raise SandboxError(f"code defines no function(s) {', '.join(missing)}")
        self.functions = list(functions)
        self.timeout_s = WATCHDOG_S
        try:
            command = walled_command(
                Path(__file__).with_name("sandbox_worker.py"),
                [str(MEMORY_LIMIT_BYTES), ",".join(BUILTINS), str(call_timeout_s)],
            )
        except WallUnavailable as e:
            raise SandboxError(f"refusing to run generated code: {e}") from None
        self._proc = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        reply = self._ask({"code": code, "functions": self.functions})
        if "refused" in reply or "error" in reply:
            self.close()
            raise SandboxError(
                f"refusing to run generated code: {reply['refused']}" if "refused" in reply else reply["error"]
            )

    def _ask(self, message: dict) -> dict:
        try:
            self._proc.stdin.write(json.dumps(message) + "\n")
            self._proc.stdin.flush()
            line = _readline(self._proc, self.timeout_s)
        except (BrokenPipeError, OSError):
            line = ""
        if line is None:
            self.close()
            raise SandboxError(f"generated code exceeded the {self.timeout_s:.0f} s limit")
        if not line:  # the worker is gone
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
            self.close()
            if "functions" in message:
                raise SandboxError(f"refusing to run generated code: the OS wall did not start ({self._stderr()})")
            raise SandboxError(f"the sandbox worker died (exit status {self._proc.returncode}; its memory cap?)")
        try:
            reply = json.loads(line)
        except json.JSONDecodeError:
            reply = None
        if not isinstance(reply, dict):
            self.close()
            raise SandboxError("the sandbox worker sent a reply that is not its protocol's")
        return reply

    def _stderr(self) -> str:
        """The last line the walled worker (or bubblewrap) wrote to stderr, once it has exited."""
        lines = [line.strip() for line in self._proc.stderr.read(4096).splitlines() if line.strip()]
        return lines[-1] if lines else f"exit status {self._proc.returncode}"

    def evaluate(self, states: list[dict[str, np.ndarray]]) -> np.ndarray:
        payload = [{k: np.asarray(v).tolist() for k, v in s.items()} for s in states]
        reply = self._ask({"states": payload})
        if "error" in reply:
            raise SandboxError(reply["error"])
        flags = np.array(reply.get("result"), dtype=object)
        if flags.shape != (len(states), len(self.functions)) or not all(isinstance(f, bool) for f in flags.flat):
            self.close()
            raise SandboxError("the sandbox worker sent a reply that is not its protocol's")
        return flags.astype(bool)

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()

    def __enter__(self) -> Sandbox:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _readline(proc: subprocess.Popen, timeout_s: float) -> str | None:
    """One line from the worker; "" if it has exited, None if it takes longer than ``timeout_s``."""

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    ready = sel.select(timeout_s)
    sel.close()
    if not ready:
        return None
    return proc.stdout.readline()
