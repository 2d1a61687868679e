"""Running the latest request on one background thread, and debouncing bursts of changes.

viser calls a control's callbacks on a thread pool (one thread per browser event), so two tabs, or
one slider dragged quickly, produce many concurrent calls. They all end in :meth:`LatestRunner.submit`,
which only *replaces* the pending request and cancels the one in progress: a single worker thread
takes the newest request when it is free. Runs therefore never overlap, and a burst of changes
ends with exactly one finished run, carrying the last values.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")
log = logging.getLogger(__name__)


class LatestRunner(Generic[T]):
    """Calls ``work(request, cancel)`` for the newest submitted request, one at a time.

    ``work`` must return soon after ``cancel`` is set. An exception in ``work`` is logged and
    reported to ``on_error`` (if given); the thread keeps serving requests.
    """

    def __init__(self, work: Callable[[T, threading.Event], object],
                 on_error: Callable[[T, BaseException], object] | None = None) -> None:
        self._work, self._on_error = work, on_error
        self._cond = threading.Condition()
        self._pending: T | None = None
        self._has_pending = False
        self._cancel: threading.Event | None = None  #: the run in progress (None when idle)
        self._stopped = False
        self._thread = threading.Thread(target=self._loop, name="trackviz-panel-worker", daemon=True)
        self._thread.start()

    def submit(self, request: T) -> None:
        """Make ``request`` the next run and cancel the one in progress."""
        with self._cond:
            self._pending, self._has_pending = request, True
            if self._cancel is not None:
                self._cancel.set()
            self._cond.notify_all()

    def cancel_current(self) -> None:
        """Cancel the run in progress (the pending request, if any, still runs)."""
        with self._cond:
            if self._cancel is not None:
                self._cancel.set()

    @property
    def busy(self) -> bool:
        with self._cond:
            return self._cancel is not None or self._has_pending

    @property
    def has_pending(self) -> bool:
        """A request waits for the run in progress to end."""
        with self._cond:
            return self._has_pending

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Block until no run is in progress or pending; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._cancel is None and not self._has_pending, timeout)

    def stop(self, timeout: float = 10.0) -> None:
        with self._cond:
            self._stopped = True
            self._has_pending = False
            if self._cancel is not None:
                self._cancel.set()
            self._cond.notify_all()
        self._thread.join(timeout)

    def _loop(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._has_pending or self._stopped)
                if self._stopped:
                    return
                request, self._pending, self._has_pending = self._pending, None, False
                cancel = self._cancel = threading.Event()
            try:
                self._work(request, cancel)  # type: ignore[arg-type]
            except Exception as err:  # the server must survive anything a run does
                log.exception("panel run failed")
                if self._on_error is not None:
                    try:
                        self._on_error(request, err)  # type: ignore[arg-type]
                    except Exception:
                        log.exception("panel error handler failed")
            finally:
                with self._cond:
                    self._cancel = None
                    self._cond.notify_all()


class Debouncer:
    """``trigger()`` calls ``fn()`` once ``delay`` seconds have passed without another trigger."""

    def __init__(self, delay: float, fn: Callable[[], object]) -> None:
        self.delay, self._fn = float(delay), fn
        self._lock = threading.Lock()
        self._timer: threading.Timer | None = None
        self._idle = threading.Event()
        self._idle.set()

    def trigger(self, delay: float | None = None) -> None:
        """(Re)start the wait: ``delay`` seconds from now (default :attr:`delay`)."""
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
            self._idle.clear()
            self._timer = threading.Timer(self.delay if delay is None else float(delay), self._fire)
            self._timer.daemon = True
            self._timer.start()

    def cancel(self) -> None:
        with self._lock:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            self._idle.set()

    @property
    def pending(self) -> bool:
        """A call is waiting for its quiet time to pass."""
        return not self._idle.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until no call is pending (it has fired or was cancelled)."""
        return self._idle.wait(timeout)

    def _fire(self) -> None:
        with self._lock:
            if self._timer is None or threading.current_thread() is not self._timer:
                return  # superseded by a later trigger
            self._timer = None
        try:
            self._fn()
        finally:
            with self._lock:
                if self._timer is None:
                    self._idle.set()
