"""Signals: every command stops at once on SIGINT, SIGTERM or SIGHUP, and takes its children along.

* :func:`interrupts` turns the three signals into ``KeyboardInterrupt`` in the main thread, so
  every ``finally`` runs (files completed or discarded, viewers and workers stopped). ``trackviz``
  installs it around every command.
* :func:`wait_for_stop` is how the main thread waits for one (a server until Ctrl-C).
* :func:`signals_held` makes them wait until a block ends (a file and its record made together, renames).
* :func:`first_signal_cancels` is for a run: the first signal sets an event (the run stops at the
  next kernel call and its file is completed), a second raises ``KeyboardInterrupt``.
* :func:`die_with_parent` (Linux) makes a child process receive SIGTERM when its parent dies,
  however it dies (also SIGKILL). It is the ``preexec_fn`` of the viewer and the initializer of
  the study's pool workers.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
_PR_SET_PDEATHSIG = 1


def _install(handler: Callable) -> dict:
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}


def _restore(old: dict) -> None:
    for sig, h in old.items():
        signal.signal(sig, h)


#: the stop signals received inside :func:`interrupts`: Python only prints an exception raised in a
#: ``__del__`` or a weakref callback, so a signal that lands there would otherwise be lost
_RECEIVED: list[int] = []


def _raise_interrupt(signum: int, frame: object) -> None:
    _RECEIVED.append(signum)
    raise KeyboardInterrupt


def check_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` if a stop signal arrived inside :func:`interrupts`, even one whose
    exception was swallowed (a commit of outputs calls this before it renames anything)."""
    if _RECEIVED:
        raise KeyboardInterrupt


@contextmanager
def interrupts() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP raise ``KeyboardInterrupt`` inside the block (and are remembered for
    :func:`check_interrupted`, in case Python swallowed that exception)."""
    _RECEIVED.clear()
    old = _install(_raise_interrupt)
    try:
        yield
    finally:
        _restore(old)
        _RECEIVED.clear()


#: how often a main thread waiting for a stop signal wakes [s] (:func:`wait_for_stop`)
STOP_POLL_S = 0.2


def wait_for_stop(done: Callable[[], bool] | None = None) -> None:
    """Block the main thread until a stop signal raises ``KeyboardInterrupt`` (inside :func:`interrupts`),
    or until ``done()`` is true, waking every :data:`STOP_POLL_S`.

    Not one long sleep or wait: the kernel gives a process's signal to any of its threads (viser's
    event loop, the panel's workers, rerun's), and Python's handler then runs only when the main
    thread next runs Python code. A main thread asleep for an hour, or blocked in ``waitpid``, did not
    notice a Ctrl-C that another thread received: ``trackviz serve`` on a busy machine once ignored it.
    """
    while done is None or not done():
        time.sleep(STOP_POLL_S)


@contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait until the block ends, then act as if they came then (several of
    one kind: once): a temporary file and its record, or a few renames, are never split by a Ctrl-C.

    They are held by the handlers, which Python runs in the main thread, and not by a signal mask: the
    kernel gives a process's signal to any of its threads that does not block it (rerun's, Dask's,
    pytest-xdist's), and a mask holds only its own thread's. Elsewhere than in the main thread a no-op."""
    held: list[int] = []
    old = _install(lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        _restore(old)
        for sig in dict.fromkeys(held):
            signal.raise_signal(sig)


@contextmanager
def first_signal_cancels(message: str = "trackviz: stopping (again to abort at once)") -> Iterator[threading.Event]:
    """The first stop signal sets the yielded event (and prints ``message``); a second one raises
    ``KeyboardInterrupt``. Outside the main thread the event is only set by the caller."""
    cancel = threading.Event()

    def handler(signum: int, frame: object) -> None:
        if cancel.is_set():
            raise KeyboardInterrupt
        cancel.set()
        print(f"\n{message}", file=sys.stderr)

    old = _install(handler)
    try:
        yield cancel
    finally:
        _restore(old)


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Ask the kernel to send ``sig`` to this process when its parent exits (Linux; elsewhere a
    no-op). Safe as a ``preexec_fn`` and as a pool initializer."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except OSError:  # pragma: no cover - no libc
        pass


def pool_worker_init() -> None:
    """Initializer of a worker process: it dies with its parent, and leaves the stop signals to
    the parent (a Ctrl-C at the terminal reaches every process of the group). SIGTERM (the pool's
    ``terminate()`` at its end, the parent's death) ends it quietly: the handler that a forked worker
    inherits from :func:`interrupts` would raise ``KeyboardInterrupt`` in it and print a traceback."""
    die_with_parent()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
