"""The sandbox's worker process (started by ``sandbox.py`` with ``python -I``; imports only NumPy).

Protocol: JSON lines on stdin/stdout. First ``{"code": ..., "functions": [names]}`` -> ``{"ok": true}``
or ``{"error": ...}``;
then ``{"states": [...]}`` -> ``{"result": [[bool, ...], ...]}`` or ``{"error": ...}``.
"""

import builtins
import json
import resource
import signal
import sys

import numpy as np


class CallTimeout(Exception):
    pass


def _alarm(signum, frame):
    raise CallTimeout()


def main() -> None:
    memory, allowed, per_call = int(sys.argv[1]), sys.argv[2].split(","), float(sys.argv[3])
    signal.signal(signal.SIGALRM, _alarm)
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    resource.setrlimit(resource.RLIMIT_CPU, (600, 600))
    resource.setrlimit(resource.RLIMIT_NOFILE, (16, 16))
    safe = {name: getattr(builtins, name) for name in allowed if hasattr(builtins, name)}
    out = sys.stdout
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
