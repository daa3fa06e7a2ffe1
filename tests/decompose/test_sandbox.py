"""The sandbox's two walls, each on its own: the allow-list rejects hostile code statically, and the
OS wall stops code that got past it; good code runs."""

import ast
import socket
import textwrap
from pathlib import Path

import numpy as np
import pytest

from atg_maniskill.decompose import os_wall, sandbox, sandbox_worker
from atg_maniskill.decompose.allow_list import check_source
from atg_maniskill.decompose.sandbox import Sandbox, SandboxError

STATE = {"gripper": np.array(-1.0), "mouse_pose": np.array([0, 0, 0.05, 1, 0, 0, 0.0])}


def body(code: str) -> str:
    return "def subtask_0_grasp(state):\n" + "\n".join("    " + line for line in code.splitlines())


STATIC = {
    "import": ("import os\n" + body("return True"), "line 1: no imports"),
    "from import": ("from subprocess import run\n" + body("return True"), "line 1: no imports"),
    "import in function": (body("import socket\nreturn True"), "line 2: no imports"),
    "dunder class escape": (body("return ().__class__.__bases__[0].__subclasses__()"), "attribute '__subclasses__'"),
    "dunder globals": (body("return subtask_0_grasp.__globals__"), "attribute '__globals__'"),
    "builtins name": (body("return __builtins__"), "name '__builtins__' is not allowed"),
    "open file": (body("return open('/etc/passwd')"), "name 'open' is not defined here or not allowed"),
    "exec": (body("exec('x = 1')\nreturn True"), "name 'exec'"),
    "eval": (body("return eval('1')"), "name 'eval'"),
    "getattr escape": (body("return getattr(np, 'load')"), "name 'getattr'"),
    "globals": (body("return globals()"), "name 'globals'"),
    "type": (body("return type(state)"), "name 'type'"),
    "print": ("print('hi')\n" + body("return True"), "line 1: only functions and literal constants"),
    "numpy file read": (body("return np.load('/etc/passwd')"), "np.load is not one of the allowed"),
    "numpy file write": (body("np.zeros(3).tofile('/tmp/x')\nreturn True"), "attribute 'tofile'"),
    "numpy ctypes": (body("return np.ctypeslib"), "np.ctypeslib is not one of the allowed"),
    "numpy module path": (body("return np.lib.format.open_memmap('/tmp/x')"), "np.lib.format.open_memmap"),
    "numpy os": (body("return np.os.system('ls')"), "np.os.system"),
    "numpy sys": (body("return np.sys.modules"), "np.sys.modules"),
    "numpy builtins (issue 34)": (body("return np.ma.core.builtins.open('/tmp/x', 'w')"), "np.ma.core.builtins.open"),
    "np as a value": (body("m = np\nreturn m.ma.core.builtins"), "line 2: np may only start"),
    "np passed on": (body("return len(np)"), "np may only start"),
    "np assigned": (body("np.pi = 3\nreturn True"), "np.pi is not one of the allowed"),
    "a numpy submodule alone": (body("return np.linalg"), "np.linalg is not one of the allowed"),
    "private attribute": (body("return np._core"), "np._core"),
    "attribute of a function": (body("return np.array.__module__"), "np.array.__module__"),
    "attribute of a builtin": (body("return max.__self__"), "attribute '__self__'"),
    "string format": (body("return '{0.__class__}'.format(state)"), "attribute 'format'"),
    "f-string": (body("return f'{state}' == ''"), "no f-strings"),
    "lambda": (body("f = lambda s: s\nreturn f(state)"), "line 2: no lambdas"),
    "walrus": (body("return (x := 1) > 0"), "no ':='"),
    "class": ("class A:\n    pass\n" + body("return True"), "line 1: no classes"),
    "class in function": (body("class A:\n    pass\nreturn True"), "line 2: no classes"),
    "nested function": (body("def g():\n    return 1\nreturn g()"), "no nested functions"),
    "huge exponent": (body("return 10 ** 100000000 > 0"), "exponent too large"),
    "decorator": ("@staticmethod\n" + body("return True"), "no decorators"),
    "with block": (body("with state as s:\n    return True"), "no context managers"),
    "try": (body("try:\n    return True\nexcept Exception:\n    return False"), "no exception handling"),
    "star args": ("def subtask_0_grasp(*state):\n    return True", "only plain positional parameters"),
    "keyword unpacking": (body("return dict(**state)"), "no \\*\\* unpacking"),
    "top-level call": ("x = len('a')\n" + body("return True"), "line 1: top-level assignments must be literal"),
    "oversized": (body("return True") + "\n" + "x = 1\n" * 500, "too long"),
    "undefined name": (body("return os"), "name 'os' is not defined here"),
    "deep nesting": (body("return " + "(" * 2000 + "1" + ")" * 2000), "nested too deeply|not valid Python"),
    # the exact escape of issue 34: a default argument that runs when the code is loaded
    "default argument escape (issue 34)": (
        'def subtask_0_press(state, pwn=np.ma.core.builtins.getattr(np.ma.core.builtins, "_" + "_import_" + '
        '"_")("o" + "s").system("id > F")):\n    return True',
        "line 1: no default arguments",
    ),
    "keyword-only default": ("def subtask_0_grasp(state, *, x=1):\n    return True", "no default arguments"),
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


def test_what_discriminators_need_is_allowed():
    code = textwrap.dedent('''
        """Discriminators."""
        LIMIT = (0.01, 0.02)


        def in_frame(pose, point):
            return np.asarray(point) - pose[:3]


        def subtask_0_grasp(state):
            local = in_frame(state["mouse_pose"], state["tcp_pose"][:3])
            close = [abs(v) < LIMIT[1] for v in local.tolist()]
            total = 0
            for i, ok in enumerate(close):
                if not ok:
                    continue
                total += i ** 2
            near = np.linalg.norm(local[:2], axis=0) < 0.1 and state.get("gripper", 1.0) <= -0.9
            return bool(near) if total >= 0 else all(x > 0 for x in local.shape)
    ''')
    assert [n.name for n in check_source(code).body if isinstance(n, ast.FunctionDef)] == [
        "in_frame",
        "subtask_0_grasp",
    ]


def test_good_code_runs_and_names_are_checked():
    code = body("return bool(state['gripper'] <= -0.9 and state['mouse_pose'][2] > 0.01)")
    with Sandbox(code, ["subtask_0_grasp"]) as sandbox:
        flags = sandbox.evaluate([STATE, {**STATE, "gripper": np.array(1.0)}])
    assert flags.tolist() == [[True], [False]]
    with pytest.raises(SandboxError, match="defines no function"):
        Sandbox(code, ["subtask_1_place"])


# --- wall 2, on its own: code that wall 1 would refuse is let through on purpose ---------------------------

PROBE = """
import os, socket, subprocess
ran = open("/tmp/private", "w").write("x") == 1
started = os.system("true") == 0
try:
    started = started or subprocess.run(["/usr/bin/true"]).returncode == 0
except OSError:
    pass
try:
    open(TARGET, "w").write("escaped")
    wrote = True
except OSError:
    wrote = False
try:
    s = socket.socket()
    s.settimeout(2)
    s.connect(("127.0.0.1", PORT))
    connected = True
except OSError:
    connected = False
try:
    os.setuid(0)
    root = True
except OSError:
    root = os.getuid() == 0 or os.geteuid() == 0
flags = [ran, started, wrote, connected, root]
"""
PROBE_NAMES = ["ran_unrestricted", "started_a_program", "wrote_outside_tmp", "connected", "is_root"]


def unrestricted(target: str, port: int) -> str:
    """Discriminators that run ``PROBE`` with the real builtins, reached through numpy (the escape
    that wall 1 now refuses), each returning one of its flags."""
    source = PROBE.replace("TARGET", repr(target)).replace("PORT", str(port))
    code = f"SOURCE = {source!r}\n"
    for i, name in enumerate(PROBE_NAMES):
        code += (
            f"\ndef {name}(state):\n"
            f"    scope = {{'__builtins__': np.ma.core.builtins}}\n"
            f"    np.ma.core.builtins.exec(SOURCE, scope)\n"
            f"    return scope['flags'][{i}]\n"
        )
    return code


def test_the_os_wall_stops_code_that_got_past_the_allow_list(tmp_path, monkeypatch):
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    listener.settimeout(0.5)
    target = tmp_path / "escaped.txt"
    code = unrestricted(str(target), listener.getsockname()[1])
    with pytest.raises(SandboxError, match="np.ma.core.builtins is not one of the allowed"):
        check_source(code)
    monkeypatch.setattr(
        sandbox, "function_names", lambda c: [n.name for n in ast.parse(c).body if isinstance(n, ast.FunctionDef)]
    )
    with Sandbox(code, PROBE_NAMES, call_timeout_s=5.0) as box:
        flags = dict(zip(PROBE_NAMES, box.evaluate([STATE])[0].tolist()))
    assert flags == {
        "ran_unrestricted": True,
        "started_a_program": False,
        "wrote_outside_tmp": False,
        "connected": False,
        "is_root": False,
    }
    assert not target.exists()
    with pytest.raises(TimeoutError):
        listener.accept()
    listener.close()


def test_the_worker_sees_no_secrets_and_no_project_files(monkeypatch):
    monkeypatch.setenv("ATG_VLM_API_KEY", "secret-key")
    monkeypatch.setattr(sandbox, "function_names", lambda c: ["sees_key", "sees_project", "sees_numpy"])
    peek = "def {}(state):\n    return np.ma.core.builtins.__import__('os').{}\n"
    code = (
        peek.format("sees_key", "environ.get('ATG_VLM_API_KEY') is not None")
        + peek.format("sees_project", f"path.exists({sandbox.__file__!r})")
        + peek.format("sees_numpy", f"path.exists({np.__file__!r})")
    )
    with Sandbox(code, ["sees_key", "sees_project", "sees_numpy"]) as box:
        assert box.evaluate([STATE]).tolist() == [[False, False, True]]


def test_without_bubblewrap_generated_code_is_refused_not_run_bare(monkeypatch):
    monkeypatch.setattr(os_wall.shutil, "which", lambda name: None)
    with pytest.raises(SandboxError, match="refusing to run generated code: .*needs bubblewrap"):
        Sandbox(body("return True"), ["subtask_0_grasp"])


def test_a_wall_that_does_not_start_is_refused(monkeypatch):
    monkeypatch.setattr(sandbox, "walled_command", lambda worker, args: [os_wall.bwrap_path(), "--no-such-flag"])
    with pytest.raises(SandboxError, match="the OS wall did not start"):
        Sandbox(body("return True"), ["subtask_0_grasp"])


def test_an_unknown_architecture_gets_no_filter_and_is_refused(monkeypatch):
    monkeypatch.setattr(sandbox_worker.platform, "machine", lambda: "riscv64")
    with pytest.raises(OSError, match="no seccomp filter for the riscv64"):
        sandbox_worker.lock_down(1 << 30)


@pytest.mark.parametrize("arch", list(sandbox_worker.DENIED))
def test_seccomp_program_jumps_stay_inside_it(arch):
    program = sandbox_worker.seccomp_program(arch)
    for i, (code, jt, jf, _) in enumerate(program):
        if code != sandbox_worker.RET_K:
            assert i + 1 + max(jt, jf) < len(program)
    assert program[-1][0] == sandbox_worker.RET_K and len(program) < 4096


def test_a_python_installed_under_tmp_is_bound_over_the_private_tmp_not_hidden_by_it(monkeypatch):
    monkeypatch.setattr(os_wall.sys, "prefix", "/tmp/a-checkout/.venv")
    command = os_wall.walled_command(Path(sandbox_worker.__file__), [])
    tmpfs = command.index("--tmpfs")
    assert command[tmpfs + 1] == "/tmp"
    bind = next(i for i, a in enumerate(command) if a == "--ro-bind" and command[i + 1] == "/tmp/a-checkout/.venv")
    assert tmpfs < bind
    assert ["--dir", "/tmp"] not in [command[i : i + 2] for i in range(len(command))]  # /tmp stays 1777
