"""Calls that may not take longer than a deadline: done in a child process, which is killed
when the deadline passes (the time limit of a sweep's runs, `--run-timeout`, docs/sweeps.md).

A call can be stuck where nothing in its own process can stop it: a user policy that sleeps or
loops for ever inside one step, a compiled kernel or a C call that never returns to the
interpreter (a signal handler waits for it), a call that is not in the main thread (a Dask
worker's task), where no signal reaches it. The process that waits for it can always stop it:
`call(fn, arg, timeout)` sends `fn` and `arg` to this thread's child process and waits at most
`timeout` seconds for `fn(arg)`; past it the child is killed with everything it started
(SIGKILL to its process group) and `DeadlineExceeded` is raised.

One child serves every call of its thread one after another: it is started once (the
interpreter, the modules to preload), keeps what the calls loaded (numba's compiled kernels),
and is replaced only after it was killed or died. The function, its argument and its answer
travel through a pipe (pickle, length-prefixed; the function by reference, so the child
imports its module; the child's stdout is its stderr, so what a call prints cannot reach the
pipe; its stdin is /dev/null). The child takes the parent's sys.path, so it imports the same
anisocov and the same user modules. The clock starts when the call is sent, not when the child
starts. An exception of `fn` is raised again in the parent (a KeyboardInterrupt too, after
which the child is ended). The child ends with its parent: on Linux the kernel kills it when
the thread that started it ends (PR_SET_PDEATHSIG), and everywhere it exits at the end of its
input or when its parent process is gone.

POSIX only (select on a pipe, process groups).
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import json
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import IO, Any

START_TIMEOUT_S = 120.0
"""The longest a child may take to start (interpreter and preloads); not part of any call's
deadline."""
PARENT_POLL_S = 1.0  # how often a child checks that its parent is alive


class DeadlineExceeded(TimeoutError):
    """The call did not return within its deadline; its child process was killed (`pid`)."""

    def __init__(self, timeout: float, pid: int | None) -> None:
        super().__init__(f"did not return within {timeout:g} s")
        self.timeout, self.pid = timeout, pid

    def __reduce__(self) -> tuple[type[DeadlineExceeded], tuple[float, int | None]]:
        return type(self), (self.timeout, self.pid)


class ChildFailed(RuntimeError):
    """The child process could not start, or ended without the call's answer (`pid`)."""

    def __init__(self, why: str, pid: int | None) -> None:
        super().__init__(why)
        self.why, self.pid = why, pid

    def __reduce__(self) -> tuple[type[ChildFailed], tuple[str, int | None]]:
        return type(self), (self.why, self.pid)


# --------------------------------------------------------------------------------- the pipe

_HEADER = struct.Struct(">Q")  # the length of the pickle that follows


def _send(stream: IO[bytes], obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _read_exactly(fd: int, n: int, deadline: float | None) -> bytes:
    """n bytes from fd; TimeoutError at the deadline (time.monotonic()), EOFError at its end."""
    chunks: list[bytes] = []
    while n:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            ready, _, _ = select.select([fd], [], [], min(left, 60.0))
            if not ready:
                continue
        chunk = os.read(fd, min(n, 1 << 20))
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def _recv(fd: int, deadline: float | None = None) -> Any:
    (size,) = _HEADER.unpack(_read_exactly(fd, _HEADER.size, deadline))
    return pickle.loads(_read_exactly(fd, size, deadline))


# -------------------------------------------------------------------------------- the child

_BOOT = (
    "import json, sys; sys.path[:] = json.loads(sys.argv[1]); "
    "from anisocov.study.deadline import _child_main; _child_main(int(sys.argv[2]), sys.argv[3:])"
)
"""The child's program: the parent's sys.path, then `_child_main(parent pid, preloads)`."""


def _die_with_parent(parent: int) -> None:
    """End this child when its parent is gone: PR_SET_PDEATHSIG on Linux, and everywhere a
    thread that checks the parent's pid."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="anisocov-parent-watch", daemon=True).start()


def _child_main(parent: int, preload: Sequence[str]) -> None:
    """The child: answer every (fn, arg) read from stdin with ("return", fn(arg)) or
    ("raise", exception); ends at the end of its input, or after a KeyboardInterrupt."""
    _die_with_parent(parent)
    calls = os.fdopen(os.dup(0), "rb", buffering=0)
    answers = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)  # a call that reads its input gets nothing, not the next call
    os.dup2(2, 1)  # what a call prints goes to stderr, not into the answers
    os.close(devnull)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides (it is in another session)
    import logging

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s: %(message)s")
    for name in preload:
        importlib.import_module(name)
    _send(answers, ("ready", os.getpid()))
    while True:
        try:
            fn, arg = _recv(calls.fileno())
        except EOFError:
            return
        try:
            answer = ("return", fn(arg))
        except BaseException as err:
            answer = ("raise", err)
        try:
            _send(answers, answer)
        except Exception as err:  # an answer that does not pickle
            _send(answers, ("raise", ChildFailed(f"answered with {type(err).__name__}", None)))
        if answer[0] == "raise" and isinstance(answer[1], KeyboardInterrupt):
            return


class Child:
    """A child process that answers calls one after another (`call` keeps one per thread;
    benchmarks/run_timeout_overhead.py times its start)."""

    def __init__(self, preload: Sequence[str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _BOOT, json.dumps(sys.path), str(os.getpid()), *preload],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            start_new_session=True,  # its own process group: killed with what it started
        )
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.pid, self.stdin, self.fd = self.proc.pid, self.proc.stdin, self.proc.stdout.fileno()
        _LIVE.add(self)
        try:
            kind, pid = _recv(self.fd, time.monotonic() + START_TIMEOUT_S)
            if kind != "ready" or pid != self.pid:
                raise ValueError(f"it answered {kind!r}")
        except TimeoutError:
            self.kill()
            raise ChildFailed(f"did not start within {START_TIMEOUT_S:g} s", self.pid) from None
        except EOFError:
            why = self._ended()
            self.kill()
            raise ChildFailed(f"did not start ({why})", self.pid) from None
        except Exception as err:
            self.kill()
            raise ChildFailed(f"did not start ({type(err).__name__}: {err})", self.pid) from None
        except BaseException:
            self.kill()
            raise

    def alive(self) -> bool:
        return self.proc.poll() is None

    def call(self, fn: Callable[[Any], Any], arg: Any, timeout: float) -> Any:
        """fn(arg) in the child; DeadlineExceeded after `timeout` seconds (the child is then
        killed), ChildFailed if it ended without an answer, _Gone if it had died before."""
        try:
            _send(self.stdin, (fn, arg))
        except OSError:  # it died while it waited: the call did not start
            self.kill()
            raise _Gone from None
        try:
            kind, value = _recv(self.fd, time.monotonic() + timeout)
        except TimeoutError:
            self.kill()
            raise DeadlineExceeded(timeout, self.pid) from None
        except EOFError:
            why = self._ended()
            self.kill()
            raise ChildFailed(f"ended before its answer ({why})", self.pid) from None
        except Exception as err:  # an answer that is not one
            self.kill()
            raise ChildFailed(f"answered badly ({type(err).__name__}: {err})", self.pid) from None
        except BaseException:  # Ctrl-C, SIGTERM here: the call in flight goes with the child
            self.kill()
            raise
        if kind == "raise":
            if isinstance(value, KeyboardInterrupt):
                self.kill()  # it has ended, or is about to
            raise value
        return value

    def _ended(self) -> str:
        try:
            code = self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return "it does not answer"
        if code < 0:
            return f"killed by {signal.Signals(-code).name}"
        return f"exit status {code}"

    def kill(self) -> None:
        """Kill the child and whatever it started (its process group), and reap it."""
        _LIVE.discard(self)
        if self.proc.poll() is None:
            with contextlib.suppress(OSError):
                os.killpg(self.pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                self.proc.kill()
        with contextlib.suppress(Exception):
            self.proc.wait(timeout=10)
        for stream in (self.proc.stdin, self.proc.stdout):
            with contextlib.suppress(OSError):
                if stream is not None:
                    stream.close()


class _Gone(Exception):
    """The child was found dead before it took the call."""


_LIVE: set[Child] = set()  # every child of this process, for `close_children` at exit
_local = threading.local()  # this thread's child


def call(fn: Callable[[Any], Any], arg: Any, timeout: float, preload: Sequence[str] = ()) -> Any:
    """fn(arg) in this thread's child process, within `timeout` seconds; raises
    DeadlineExceeded (the child killed), ChildFailed (it could not start or died), or what
    fn raised. fn must pickle by reference (a module-level function). preload: modules a new
    child imports before it is ready (not counted in the timeout)."""
    for attempt in (1, 2):
        child: Child | None = getattr(_local, "child", None)
        if child is None or not child.alive():
            _local.child = None
            _local.child = child = Child(preload)
        try:
            return child.call(fn, arg, timeout)
        except _Gone:  # it died while idle (killed from outside): start another once
            _local.child = None
            if attempt == 2:
                raise ChildFailed("ended before it took the call", child.pid) from None
        except BaseException:
            if not child.alive():
                _local.child = None
            raise
    raise AssertionError("unreachable")  # pragma: no cover


def close_child() -> None:
    """End this thread's child process (when the calls that used it are done)."""
    child: Child | None = getattr(_local, "child", None)
    _local.child = None
    if child is not None:
        child.kill()


@atexit.register
def close_children() -> None:
    """End every child process of this process (at exit)."""
    for child in list(_LIVE):
        child.kill()


__all__ = ["Child", "ChildFailed", "DeadlineExceeded", "call", "close_child"]
