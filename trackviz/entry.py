"""The ``trackviz`` console command. The CLI (rerun, numpy, the solver) is imported inside the
Ctrl-C guard, so that an interrupt during the first second of start-up exits quietly too.

Once the command is over, the process ends at once on a stop signal: an interrupted command has
completed or discarded its files and stopped its children in its ``finally`` blocks, so nothing is
left for the interpreter's own shutdown (which, with the compiled libraries loaded, takes seconds),
and a signal during that shutdown ends it."""

from __future__ import annotations

import os
import signal
import sys

EXIT_INTERRUPTED = 130
_STOP = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def _end_now(signum: int = 0, frame: object = None) -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(EXIT_INTERRUPTED)


_SIGNALLED: list[int] = []


def _interrupted(signum: int, frame: object) -> None:
    _SIGNALLED.append(signum)
    raise KeyboardInterrupt


def main() -> int:
    for sig in _STOP:  # SIGTERM and SIGHUP too, from the first instruction (not only Ctrl-C)
        signal.signal(sig, _interrupted)
    try:
        from .cli import main as cli_main
    except BaseException:
        # a signal during the imports: the KeyboardInterrupt, or what an extension module's import made of
        # it (numpy's C extensions report an ImportError when interrupted while loading)
        if not _SIGNALLED:
            raise
        print("trackviz: interrupted", file=sys.stderr)
        _end_now()
    rc = cli_main()
    for sig in _STOP:  # the command is over: a signal now ends the process at once
        signal.signal(sig, _end_now)
    if rc == EXIT_INTERRUPTED:
        _end_now()
    return rc
