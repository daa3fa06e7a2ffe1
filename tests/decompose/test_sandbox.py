"""The sandbox rejects hostile code (statically, or by isolation and limits) and runs good code."""

import numpy as np
import pytest

from atg_maniskill.decompose.sandbox import Sandbox, SandboxError, check_source

STATE = {"gripper": np.array(-1.0), "mouse_pose": np.array([0, 0, 0.05, 1, 0, 0, 0.0])}


def body(code: str) -> str:
    return "def subtask_0_grasp(state):\n" + "\n".join("    " + line for line in code.splitlines())


STATIC = {
    "import": ("import os\n" + body("return True"), "no imports"),
    "from import": ("from subprocess import run\n" + body("return True"), "no imports"),
    "import in function": (body("import socket\nreturn True"), "no imports"),
    "dunder class escape": (body("return ().__class__.__bases__[0].__subclasses__()"), "dunder"),
    "dunder globals": (body("return subtask_0_grasp.__globals__"), "dunder"),
    "builtins name": (body("return __builtins__"), "not allowed"),
    "open file": (body("return open('/etc/passwd').read()"), "'open' is not allowed"),
    "exec": (body("exec('x = 1')\nreturn True"), "'exec' is not allowed"),
    "eval": (body("return eval('1')"), "'eval' is not allowed"),
    "getattr escape": (body("return getattr(np, 'load')"), "'getattr' is not allowed"),
    "globals": (body("return globals()"), "'globals' is not allowed"),
    "numpy file read": (body("return np.load('/etc/passwd')"), "'load' is not allowed"),
    "numpy file write": (body("np.zeros(3).tofile('/tmp/x')\nreturn True"), "'tofile' is not allowed"),
    "numpy ctypes": (body("return np.ctypeslib"), "'ctypeslib' is not allowed"),
    "private attribute": (body("return np._core"), "private"),
    "class": ("class A:\n    pass\n" + body("return True"), "no classes"),
    "huge exponent": (body("return 10 ** 100000000 > 0"), "exponent too large"),
    "dunder string": (body("return '__import__' in state"), "'__'"),
    "decorator": ("@staticmethod\n" + body("return True"), "no decorators"),
    "top-level call": ("print('hi')\n" + body("return True"), "'print' is not allowed"),
    "with block": (body("with state as s:\n    return True"), "no context managers"),
    "oversized": (body("return True") + "\n" + "x = 1\n" * 500, "too long"),
}


@pytest.mark.parametrize("name", list(STATIC))
def test_hostile_code_is_rejected_with_the_line_and_rule(name):
    code, rule = STATIC[name]
    with pytest.raises(SandboxError, match=rule):
        check_source(code)


RUNTIME = {
    "infinite loop": (body("while True:\n    pass"), "time limit"),
    "huge allocation": (body("n = 1000000\nreturn np.ones((n, n)).sum() > 0"), "memory"),
    "slow loop": (body("x = 0\nfor i in range(1000000000):\n    x += i\nreturn x > 0"), "time limit"),
    "huge zeros": (body("return np.zeros(10 ** 12).sum() > 0"), "memory"),
    "crash": (body("return state['missing'] > 0"), "KeyError"),
}


@pytest.mark.parametrize("name", list(RUNTIME))
def test_hostile_code_at_run_time_is_stopped(name):
    code, message = RUNTIME[name]
    with Sandbox(code, ["subtask_0_grasp"]) as sandbox:
        with pytest.raises(SandboxError, match=message):
            sandbox.evaluate([STATE])


def test_no_filesystem_or_network_even_through_numpy_objects():
    # attribute chains that would reach the os module or file objects are caught statically
    for code in [body("return np.lib.format.open_memmap('/tmp/x')"), body("return np.os.system('ls')"),
                 body("return np.sys.modules")]:
        with pytest.raises(SandboxError):
            check_source(code)


def test_good_code_runs_and_names_are_checked():
    code = body("return bool(state['gripper'] <= -0.9 and state['mouse_pose'][2] > 0.01)")
    with Sandbox(code, ["subtask_0_grasp"]) as sandbox:
        flags = sandbox.evaluate([STATE, {**STATE, "gripper": np.array(1.0)}])
    assert flags.tolist() == [[True], [False]]
    with pytest.raises(SandboxError, match="defines no function"):
        Sandbox(code, ["subtask_1_place"])
