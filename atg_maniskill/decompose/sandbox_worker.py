"""The sandbox's worker process, started inside the OS wall (``os_wall.py``) with ``python -I``.

It imports only the standard library and NumPy, then locks itself down before it reads any code:
resource limits, then a seccomp filter (``lock_down``). Only then does it serve.

Protocol: JSON lines on stdin/stdout. First ``{"code": ..., "functions": [names]}`` -> ``{"ok": true}``
or ``{"error": ...}``; then ``{"states": [...]}`` -> ``{"result": [[bool, ...], ...]}`` or ``{"error": ...}``.
A worker that cannot lock itself down answers the first message with ``{"refused": why}``.
"""

import builtins
import ctypes
import errno
import json
import os
import platform
import resource
import signal
import struct
import sys
import warnings

import numpy as np

# Syscalls that fail with EPERM once locked down, per architecture (x86_64 / aarch64 numbers).
# clone is allowed only with CLONE_THREAD (threads, not processes); clone3 answers ENOSYS, so that
# glibc falls back to clone, where the flag can be read (clone3 passes its flags in memory).
DENIED = {
    "x86_64": dict(
        socket=41,
        connect=42,
        accept=43,
        bind=49,
        listen=50,
        socketpair=53,
        fork=57,
        vfork=58,
        execve=59,
        ptrace=101,
        setuid=105,
        setgid=106,
        setreuid=113,
        setregid=114,
        setgroups=116,
        setresuid=117,
        setresgid=119,
        setfsuid=122,
        setfsgid=123,
        pivot_root=155,
        chroot=161,
        mount=165,
        umount2=166,
        swapon=167,
        reboot=169,
        init_module=175,
        kexec_load=246,
        add_key=248,
        request_key=249,
        keyctl=250,
        unshare=272,
        perf_event_open=298,
        name_to_handle_at=303,
        open_by_handle_at=304,
        setns=308,
        process_vm_readv=310,
        process_vm_writev=311,
        finit_module=313,
        bpf=321,
        execveat=322,
        userfaultfd=323,
        io_uring_setup=425,
        accept4=288,
    ),
    "aarch64": dict(
        socket=198,
        connect=203,
        accept=202,
        bind=200,
        listen=201,
        socketpair=199,
        execve=221,
        ptrace=117,
        setuid=146,
        setgid=144,
        setreuid=145,
        setregid=143,
        setgroups=159,
        setresuid=147,
        setresgid=149,
        setfsuid=151,
        setfsgid=152,
        pivot_root=41,
        chroot=51,
        mount=40,
        umount2=39,
        swapon=224,
        reboot=142,
        init_module=105,
        kexec_load=104,
        add_key=217,
        request_key=218,
        keyctl=219,
        unshare=97,
        perf_event_open=241,
        name_to_handle_at=264,
        open_by_handle_at=265,
        setns=268,
        process_vm_readv=270,
        process_vm_writev=271,
        finit_module=273,
        bpf=280,
        execveat=281,
        userfaultfd=282,
        io_uring_setup=425,
        accept4=242,
    ),
}
CLONE = {"x86_64": 56, "aarch64": 220}
CLONE3 = 435
AUDIT_ARCH = {"x86_64": 0xC000003E, "aarch64": 0xC00000B7}
CLONE_THREAD = 0x00010000
X32_SYSCALL_BIT = 0x40000000

# classic BPF and seccomp constants (linux/filter.h, linux/seccomp.h, linux/prctl.h)
LD_ABS_W, JEQ_K, JGE_K, JSET_K, RET_K = 0x20, 0x15, 0x35, 0x45, 0x06
RET_ALLOW, RET_ERRNO, RET_KILL_PROCESS = 0x7FFF0000, 0x00050000, 0x80000000
PR_SET_NO_NEW_PRIVS, PR_SET_SECCOMP, SECCOMP_MODE_FILTER = 38, 22, 2
FILE_BYTES = 1 << 20
"""The largest file the worker may write (its /tmp is also size-capped by the wall)."""


class CallTimeout(Exception):
    pass


def _alarm(signum, frame):
    raise CallTimeout()


def seccomp_program(arch: str) -> list[tuple[int, int, int, int]]:
    """The filter as (code, jt, jf, k) instructions: wrong architecture kills, denied calls fail."""
    deny = RET_ERRNO | errno.EPERM
    program = [
        (LD_ABS_W, 0, 0, 4),
        (JEQ_K, 1, 0, AUDIT_ARCH[arch]),
        (RET_K, 0, 0, RET_KILL_PROCESS),
        (LD_ABS_W, 0, 0, 0),
    ]
    if arch == "x86_64":  # the x32 ABI reaches the same calls under other numbers
        program += [(JGE_K, 0, 1, X32_SYSCALL_BIT), (RET_K, 0, 0, deny)]
    for number in sorted(DENIED[arch].values()):
        program += [(JEQ_K, 0, 1, number), (RET_K, 0, 0, deny)]
    program += [(JEQ_K, 0, 1, CLONE3), (RET_K, 0, 0, RET_ERRNO | errno.ENOSYS)]
    # clone: load the low word of its flags (args[0], offset 16) and allow it only for a thread
    program += [
        (JEQ_K, 0, 3, CLONE[arch]),
        (LD_ABS_W, 0, 0, 16),
        (JSET_K, 1, 0, CLONE_THREAD),
        (RET_K, 0, 0, deny),
        (RET_K, 0, 0, RET_ALLOW),
    ]
    return program


def lock_down(memory_bytes: int) -> None:
    """Resource limits, then the seccomp filter; raises ``OSError`` if the kernel refuses."""
    arch = platform.machine()
    if arch not in DENIED:
        raise OSError(f"no seccomp filter for the {arch} architecture (known: {', '.join(DENIED)})")
    resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    resource.setrlimit(resource.RLIMIT_CPU, (600, 600))
    resource.setrlimit(resource.RLIMIT_NOFILE, (16, 16))
    resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_BYTES, FILE_BYTES))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    program = seccomp_program(arch)
    raw = b"".join(struct.pack("HBBI", *instruction) for instruction in program)
    filters = ctypes.create_string_buffer(raw, len(raw))

    class SockFprog(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_void_p)]

    fprog = SockFprog(len(program), ctypes.cast(filters, ctypes.c_void_p))
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
    if libc.prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_NO_NEW_PRIVS) failed")
    if libc.prctl(PR_SET_SECCOMP, SECCOMP_MODE_FILTER, ctypes.addressof(fprog), 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "the kernel refused the seccomp filter")


def main() -> None:
    memory, allowed, per_call = int(sys.argv[1]), sys.argv[2].split(","), float(sys.argv[3])
    signal.signal(signal.SIGALRM, _alarm)
    out = sys.stdout
    try:
        lock_down(memory)
    except OSError as e:
        sys.stdin.readline()
        out.write(json.dumps({"refused": f"the worker could not lock itself down: {e}"}) + "\n")
        out.flush()
        return
    # Nothing reads stderr once the worker runs: NumPy's warnings must not fill its pipe.
    warnings.simplefilter("ignore")
    os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
    safe = {name: getattr(builtins, name) for name in allowed if hasattr(builtins, name)}
    functions = []
    for line in sys.stdin:
        message = json.loads(line)
        try:
            if "code" in message:
                scope = {"__builtins__": safe, "np": np}
                exec(compile(message["code"], "<discriminators>", "exec"), scope)
                missing = [n for n in message["functions"] if not callable(scope.get(n))]
                if missing:
                    raise NameError(f"missing function(s) {', '.join(missing)}")
                functions = [scope[n] for n in message["functions"]]
                reply = {"ok": True}
            else:
                rows = []
                for state in message["states"]:
                    s = {k: np.asarray(v, dtype=float) for k, v in state.items()}
                    row = []
                    for f in functions:
                        signal.setitimer(signal.ITIMER_REAL, per_call)
                        try:
                            row.append(bool(f(s)))
                        finally:
                            signal.setitimer(signal.ITIMER_REAL, 0)
                    rows.append(row)
                reply = {"result": rows}
        except CallTimeout:
            reply = {"error": f"a discriminator call exceeded the {per_call} s time limit"}
        except MemoryError:
            reply = {"error": "generated code ran out of its memory cap"}
        except Exception as e:  # the generated code's own bugs: report, keep serving
            reply = {"error": f"generated code raised {type(e).__name__}: {e}"}
        out.write(json.dumps(reply) + "\n")
        out.flush()


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    main()
