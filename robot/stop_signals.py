"""The signals that end a process, handled the same way everywhere (standard library only: the console
script installs them before anything heavy is imported).

Ctrl-C (SIGINT), SIGTERM (`kill`, a service manager), SIGHUP (the terminal closed, an SSH session
dropped, the parent process died) and SIGQUIT (Ctrl-\\) all end the command: outside a show as an
`Interrupted` exception (a KeyboardInterrupt: files being written are cleaned up, one line, exit code
128 + the signal's number); during a show as a stop request (robot/show/session.py `stop_on_signals`:
the robot ramps to rest first, with its line and report).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
from collections.abc import Iterator

ENDING_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                       if hasattr(signal, name))
PR_SET_PDEATHSIG = 1  # prctl(2): the signal this process gets when its parent dies (Linux)


class Interrupted(KeyboardInterrupt):
    """A signal that ends the process came (not during a show): `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(describe(signum))
        self.signum = signum


def describe(signum: int) -> str:
    """How a stop by this signal reads in a report: `stopped (SIGHUP: the terminal closed)`."""
    names = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}
    if hasattr(signal, "SIGHUP"):
        names[signal.SIGHUP] = "SIGHUP: the terminal closed or the parent process ended"
    if hasattr(signal, "SIGQUIT"):
        names[signal.SIGQUIT] = "SIGQUIT"
    return f"stopped ({names.get(signum, signal.Signals(signum).name)})"


def exit_code(interrupted: KeyboardInterrupt) -> int:
    """128 + the signal's number, as a shell reports a process a signal ended (130 for Ctrl-C)."""
    return 128 + getattr(interrupted, "signum", signal.SIGINT)


def _raise(signum: int, frame: object) -> None:
    if hasattr(signal, "SIGHUP") and signum == signal.SIGHUP:
        detach_terminal()
    raise Interrupted(signum)


def interrupt_on_signals() -> None:
    """From now on every ending signal raises `Interrupted` in the main thread (as Ctrl-C raises
    KeyboardInterrupt), and the parent's death is a SIGHUP (Linux)."""
    for sig in ENDING_SIGNALS:
        signal.signal(sig, _raise)
    die_with_parent()


def die_with_parent() -> None:
    """Ask the kernel for a SIGHUP when the parent process dies (Linux; elsewhere nothing): a supervisor
    killed with `kill -9` then stops the show as a closed terminal does."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        parent = os.getppid()
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGHUP, 0, 0, 0)
        if os.getppid() != parent:  # it died before the request was made
            os.kill(os.getpid(), signal.SIGHUP)


def detach_terminal() -> None:
    """The terminal is gone (SIGHUP): stdout and stderr that were on it go to /dev/null from now on, so
    that the lines of a safe stop cannot fail with EIO half way through it (a log file is kept)."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError, AttributeError):
                if os.isatty(stream.fileno()):
                    stream.flush()
                    os.dup2(devnull, stream.fileno())
        os.close(devnull)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Ending signals are held back meanwhile (delivered after): a child process started in here begins
    with them blocked too (the mask is inherited), so it can ignore them before one reaches it."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, ENDING_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def ignore_ending_signals() -> None:
    """In a helper process (the simulator): every ending signal ignored, then unblocked (held ones are
    dropped) — the controller decides how the show ends."""
    for sig in ENDING_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, ENDING_SIGNALS)
