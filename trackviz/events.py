"""Discrete events found in the recorded rows: sleeper passages and loss / return of contact.

:class:`EventDetector` is fed the solver's chunks in order and remembers the last row of the
previous chunk, so an event on a chunk boundary is found exactly once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver import Result


@dataclass(frozen=True)
class Event:
    step: int
    time: float
    wheel_x: float  #: x of wheel 0 at the event [m]
    text: str
    level: str = "INFO"  #: a rerun TextLogLevel name: INFO, WARN, ERROR


class EventDetector:
    """Turns chunks of a :class:`~solver.Result` into :class:`Event` lists.

    ``contact_events``: report contact lost / re-established (a Hertz contact's compression
    δ ≤ 0); a bilateral linear contact never loses contact, so pass ``False`` for it.
    """

    def __init__(self, sleeper_x: np.ndarray, contact_events: bool = True) -> None:
        self.sleeper_x = np.asarray(sleeper_x, dtype=float)
        self.contact_events = contact_events
        self._prev_bay: np.ndarray | None = None  #: per wheel: number of sleepers at x <= wheel_x
        self._prev_contact: np.ndarray | None = None

    def feed(self, chunk: Result) -> list[Event]:
        if chunk.n_rows == 0:
            return []
        bay = np.searchsorted(self.sleeper_x, chunk.wheel_x, side="right")  # (n, nw)
        contact = chunk.compression > 0
        prev_bay = bay[:1] if self._prev_bay is None else self._prev_bay[None, :]
        prev_contact = contact[:1] if self._prev_contact is None else self._prev_contact[None, :]
        events: list[Event] = []
        all_bay = np.concatenate([prev_bay, bay])
        rows, wheels = np.nonzero(all_bay[1:] != all_bay[:-1])
        for r, w in zip(rows, wheels, strict=True):
            b0, b1 = all_bay[r, w], all_bay[r + 1, w]
            for j in range(min(b0, b1), max(b0, b1)):
                events.append(self._event(chunk, r, f"wheel {w} passes sleeper {j} (x = {self.sleeper_x[j]:.3f} m)"))
        if self.contact_events:
            all_c = np.concatenate([prev_contact, contact])
            rows, wheels = np.nonzero(all_c[1:] != all_c[:-1])
            for r, w in zip(rows, wheels, strict=True):
                if all_c[r + 1, w]:
                    events.append(self._event(chunk, r, f"wheel {w}: contact re-established", "INFO"))
                else:
                    events.append(self._event(chunk, r, f"wheel {w}: contact lost", "WARN"))
        self._prev_bay, self._prev_contact = bay[-1].copy(), contact[-1].copy()
        events.sort(key=lambda e: e.step)
        return events

    @staticmethod
    def _event(chunk: Result, r: int, text: str, level: str = "INFO") -> Event:
        return Event(int(chunk.step[r]), float(chunk.time[r]), float(chunk.wheel_x[r, 0]), text, level)
