"""Wall 2 around generated discriminator code: the operating system's, around the worker process.

Chosen: bubblewrap (Debian's ``bubblewrap``, the sandbox Flatpak uses) for namespaces and mounts,
then a seccomp filter the worker installs on itself (``sandbox_worker.lock_down``). Why these: both
are kernel mechanisms that hold even if the code gets out of Python's restrictions (wall 1), they
need no daemon and no root, and bubblewrap is a small, audited setuid-free tool rather than our own
mount code. What the worker then has:

- a new root holding only Python, NumPy, the system libraries and the worker file, all read-only;
  its only writable place is a private, empty, size-capped ``/tmp``;
- new network, PID, IPC and UTS namespaces: no interface but a down loopback, no other process;
- no root: run by root, bubblewrap drops to ``nobody`` through util-linux's ``setpriv`` (real and
  saved ids, no groups, no capabilities, ``no_new_privs``); run by a user, it maps that user to
  ``nobody`` in a new user namespace with every capability dropped;
- an empty environment (no API keys), and it dies with its parent;
- seccomp: ``execve``, ``fork``, sockets, ``ptrace``, mounts, namespaces and the ``set*id`` calls fail.

If any of this is missing (no ``bwrap``, no namespaces, no seccomp), the sandbox refuses to run
generated code and says what is missing; it never runs it bare.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import numpy as np

WORKER_PATH = "/atg/sandbox_worker.py"
"""Where the worker file appears inside the wall."""
NOBODY = 65534
TMP_BYTES = 16 * 2**20
"""Size of the worker's private ``/tmp``."""
INSTALL_HINT = "install bubblewrap (Debian/Ubuntu: apt-get install bubblewrap)"


class WallUnavailable(RuntimeError):
    """This machine lacks something the OS wall needs; the message says what."""


def bwrap_path() -> str:
    """The ``bwrap`` executable; ``WallUnavailable`` if there is none."""
    found = shutil.which("bwrap")
    if found is None:
        raise WallUnavailable(
            f"the sandbox for generated code needs bubblewrap, which is not installed; {INSTALL_HINT}"
        )
    return found


def _parents(paths: list[str]) -> list[str]:
    """bwrap arguments creating the missing parent folders of ``paths``, world-readable (bwrap's own
    would be root's only, which nobody cannot enter)."""
    args, made = [], {"/tmp"}  # the private /tmp exists already, and must stay writable by nobody
    for path in paths:
        for parent in reversed(Path(path).parents[:-1]):
            if str(parent) not in made:
                made.add(str(parent))
                args += ["--perms", "0755", "--dir", str(parent)]
    return args


def _read_only_tree() -> list[str]:
    """bwrap arguments that mount the system libraries, Python and NumPy read-only at their paths."""
    args: list[str] = []
    for top in ("/usr", "/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        path = Path(top)
        if path.is_symlink():
            args += ["--symlink", os.readlink(path), top]
        elif path.is_dir():
            args += ["--ro-bind", top, top]
    args += ["--ro-bind-try", "/etc/ld.so.cache", "/etc/ld.so.cache"]
    numpy_site = str(Path(np.__file__).resolve().parents[1])
    python_dirs = {str(Path(p).resolve()) for p in (sys.base_prefix, sys.prefix, numpy_site)}
    own = [d for d in sorted(python_dirs) if not d.startswith(("/usr/", "/bin/", "/lib"))]
    args += _parents(own + [WORKER_PATH])
    for directory in own:  # parents before children, so both mounts stay visible
        args += ["--ro-bind", directory, directory]
    return args


def walled_command(worker_file: Path, worker_args: list[str]) -> list[str]:
    """The command line that runs ``python -I worker_file worker_args`` inside the wall."""
    python = str(Path(sys.executable).absolute())
    args = [
        bwrap_path(),
        # the private /tmp first: Python installed under /tmp (a checkout there) is then bound on top
        # of it, read-only, instead of being hidden by it
        "--size",
        str(TMP_BYTES),
        "--perms",
        "1777",
        "--tmpfs",
        "/tmp",
        *_read_only_tree(),
        "--ro-bind",
        str(Path(worker_file).resolve()),
        WORKER_PATH,
        "--proc",
        "/proc",
        "--dev",
        "/dev",
        "--chdir",
        "/tmp",
        "--unshare-ipc",
        "--unshare-pid",
        "--unshare-net",
        "--unshare-uts",
        "--unshare-cgroup-try",
        "--die-with-parent",
        "--new-session",
        "--clearenv",
        "--setenv",
        "OPENBLAS_NUM_THREADS",
        "1",
        "--setenv",
        "OMP_NUM_THREADS",
        "1",
        "--setenv",
        "MKL_NUM_THREADS",
        "1",
    ]
    inner = [python, "-I", WORKER_PATH, *worker_args]
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            raise WallUnavailable(
                "the sandbox runs as root and needs util-linux's setpriv to drop to nobody; install util-linux"
            )
        inner = [
            setpriv,
            f"--reuid={NOBODY}",
            f"--regid={NOBODY}",
            "--clear-groups",
            "--inh-caps=-all",
            "--bounding-set=-all",
            "--no-new-privs",
            "--",
            *inner,
        ]
    else:
        args += ["--unshare-user", "--uid", str(NOBODY), "--gid", str(NOBODY), "--cap-drop", "ALL"]
    return [*args, "--", *inner]
