"""A sandbox for generated discriminator code (from a VLM or from ``synth``).

Two walls. **Static:** the source is parsed and every node checked against an allow-list: only
function definitions and constant assignments at top level; no imports (``np`` is provided); no
names or attributes starting with ``_``; no ``open``, ``exec``, ``eval``, ``getattr``, ``globals``
and the like; no NumPy I/O (``np.load``, ``tofile`` ...); bounded size. A rejection names the line
and the rule. **Dynamic:** accepted code runs in a separate Python process (``-I``, started from
this file, importing only NumPy) with a minimal set of builtins, a CPU-time and memory cap, and a
per-call time limit; a call that overruns kills the process.
"""

from __future__ import annotations

import ast
import json
import selectors
import subprocess
import sys
from pathlib import Path

import numpy as np

MAX_SOURCE_CHARS = 20_000
MAX_LINES = 400
CALL_TIMEOUT_S = 0.5
"""Limit for one discriminator call on one state (s)."""
WATCHDOG_S = 30.0
"""Limit for one batch request; past it the worker is killed (e.g. stuck inside a NumPy call)."""
MEMORY_LIMIT_BYTES = 1 << 30

BANNED_NAMES = {
    "open", "exec", "eval", "compile", "getattr", "setattr", "delattr", "globals", "locals", "vars",
    "input", "breakpoint", "help", "memoryview", "type", "object", "super", "dir", "id", "classmethod",
    "staticmethod", "property", "exit", "quit", "print", "__import__", "__builtins__",
}
BANNED_ATTRIBUTES = {
    "load", "save", "savez", "savez_compressed", "savetxt", "loadtxt", "genfromtxt", "fromfile", "tofile",
    "memmap", "ctypeslib", "lib", "DataSource", "f2py", "testing", "distutils", "show_config", "dump",
    "dumps", "fromregex", "ctypes", "frompyfunc", "vectorize", "piecewise", "os", "sys",
}
ALLOWED_BUILTINS = ("abs", "all", "any", "bool", "enumerate", "float", "int", "len", "max", "min", "range",
                    "reversed", "round", "sorted", "sum", "zip", "list", "tuple", "dict", "True", "False", "None")
FORBIDDEN_NODES = {
    ast.Import: "no imports (np is provided)", ast.ImportFrom: "no imports (np is provided)",
    ast.ClassDef: "no classes", ast.AsyncFunctionDef: "no async code", ast.Await: "no async code",
    ast.Yield: "no generators", ast.YieldFrom: "no generators", ast.Global: "no global state",
    ast.Nonlocal: "no nonlocal state", ast.With: "no context managers", ast.AsyncWith: "no context managers",
    ast.Try: "no exception handling", ast.Raise: "no raise", ast.Delete: "no del",
}


class SandboxError(ValueError):
    """Generated code was rejected or failed when run."""


def check_source(code: str) -> ast.Module:
    """Parse and check ``code``; raises ``SandboxError('line N: rule')`` on the first violation."""
    if len(code) > MAX_SOURCE_CHARS or code.count("\n") > MAX_LINES:
        raise SandboxError(f"code too long ({len(code)} chars, {code.count(chr(10)) + 1} lines; "
                           f"limits {MAX_SOURCE_CHARS} / {MAX_LINES})")
    try:
        tree = ast.parse(code)
    except SyntaxError as e:
        raise SandboxError(f"line {e.lineno}: not valid Python ({e.msg})") from None
    for node in ast.walk(tree):
        line = getattr(node, "lineno", "?")
        for kind, rule in FORBIDDEN_NODES.items():
            if isinstance(node, kind):
                raise SandboxError(f"line {line}: {rule}")
        if isinstance(node, ast.Name):
            if node.id.startswith("_") or node.id in BANNED_NAMES:
                raise SandboxError(f"line {line}: name {node.id!r} is not allowed")
        elif isinstance(node, ast.Attribute):
            if node.attr.startswith("_"):
                raise SandboxError(f"line {line}: no dunder or private attribute access ({node.attr!r})")
            if node.attr in BANNED_ATTRIBUTES:
                raise SandboxError(f"line {line}: attribute {node.attr!r} is not allowed (I/O or escape)")
        elif isinstance(node, ast.FunctionDef):
            if node.decorator_list:
                raise SandboxError(f"line {line}: no decorators")
            if node.name.startswith("_"):
                raise SandboxError(f"line {line}: function names must not start with '_'")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and "__" in node.value:
            raise SandboxError(f"line {line}: strings containing '__' are not allowed")
        elif isinstance(node, (ast.BinOp)) and isinstance(node.op, ast.Pow):
            if isinstance(node.right, ast.Constant) and isinstance(node.right.value, (int, float)) and node.right.value > 64:
                raise SandboxError(f"line {line}: exponent too large")
    for node in tree.body:
        if not isinstance(node, (ast.FunctionDef, ast.Assign, ast.Expr)):
            raise SandboxError(f"line {node.lineno}: only functions and constants at top level")
        if isinstance(node, ast.Assign) and not isinstance(node.value, (ast.Constant, ast.Tuple, ast.List)):
            raise SandboxError(f"line {node.lineno}: top-level assignments must be constants")
        if isinstance(node, ast.Expr) and not isinstance(node.value, ast.Constant):
            raise SandboxError(f"line {node.lineno}: no top-level statements besides docstrings")
    return tree


def function_names(code: str) -> list[str]:
    return [n.name for n in check_source(code).body if isinstance(n, ast.FunctionDef)]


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
        self._proc = subprocess.Popen(
            [sys.executable, "-I", str(Path(__file__).with_name("sandbox_worker.py")),
             str(MEMORY_LIMIT_BYTES), ",".join(ALLOWED_BUILTINS), str(call_timeout_s)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        )
        reply = self._ask({"code": code, "functions": self.functions})
        if "error" in reply:
            self.close()
            raise SandboxError(reply["error"])

    def _ask(self, message: dict) -> dict:
        try:
            self._proc.stdin.write(json.dumps(message) + "\n")
            self._proc.stdin.flush()
            line = _readline(self._proc, self.timeout_s)
        except (BrokenPipeError, OSError):
            line = None
        if line is None:
            self.close()
            raise SandboxError(f"generated code exceeded the {self.timeout_s:.0f} s limit or its memory cap")
        return json.loads(line)

    def evaluate(self, states: list[dict[str, np.ndarray]]) -> np.ndarray:
        payload = [{k: np.asarray(v).tolist() for k, v in s.items()} for s in states]
        reply = self._ask({"states": payload})
        if "error" in reply:
            raise SandboxError(reply["error"])
        return np.array(reply["result"], dtype=bool).reshape(len(states), len(self.functions))

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
        self._proc.wait()

    def __enter__(self) -> "Sandbox":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _readline(proc: subprocess.Popen, timeout_s: float) -> str | None:
    """One line from the worker, or None if it takes longer than ``timeout_s`` or dies."""

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    ready = sel.select(timeout_s)
    sel.close()
    if not ready:
        return None
    line = proc.stdout.readline()
    return line or None
