"""THE request/retry helper of the ground-station client, sans-IO.

A :class:`Request` is: what to send (``send(attempt)``, attempt 0 first, then each resend),
which event answers it (``done(event)``), how long one attempt waits (``timeout_s``) and how
many resends follow the first attempt (``retries``). It does no I/O and reads no clock: the
adapters (:class:`gcs_tools.link.client.GcsClient`, async;
:class:`gcs_tools.link.adapters.BlockingLink`, blocking) give it ``now`` and the events, in
one loop: :meth:`Request.start`, then :meth:`Request.step` and a wait for events of the
time it returns, until it is answered or :meth:`Request.step` says it expired.
QGroundControl's command retries are this with ``send`` raising ``confirmation`` each time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["Request"]

E = TypeVar("E")


class Request(Generic[E]):
    """One request and its resends (see the module docstring)."""

    def __init__(self, send: Callable[[int], None], done: Callable[[E], bool],
                 timeout_s: float, retries: int = 0) -> None:
        if not timeout_s > 0 or retries < 0:
            raise ValueError(f"timeout_s must be > 0 and retries >= 0 (got {timeout_s}, "
                             f"{retries})")
        self.send = send
        self.done = done
        self.timeout_s = timeout_s
        """Wait of one attempt [s, the adapter's clock]."""
        self.retries = retries
        """Resends after the first attempt."""
        self.attempt = -1
        """The attempt in flight (-1 before :meth:`start`)."""
        self.answer: E | None = None
        """The event that answered (None: not yet / never)."""
        self._deadline = math.inf

    def start(self, now: float) -> None:
        """Send attempt 0 (``send(0)`` queues its datagrams)."""
        self.attempt = 0
        self.send(0)
        self._deadline = now + self.timeout_s

    def feed(self, event: E) -> bool:
        """Offer an event; True once the request is answered."""
        if self.answer is None and self.done(event):
            self.answer = event
        return self.answer is not None

    def poll(self, now: float) -> bool:
        """Resend when the attempt in flight has timed out and retries are left; True when
        datagrams were queued (the adapter flushes them)."""
        if self.answer is not None or now < self._deadline or self.attempt >= self.retries:
            return False
        self.attempt += 1
        self.send(self.attempt)
        self._deadline = now + self.timeout_s
        return True

    def expired(self, now: float) -> bool:
        """No answer, the last attempt timed out."""
        return self.answer is None and self.attempt >= self.retries and now >= self._deadline

    def step(self, now: float) -> float | None:
        """The adapters' one loop step at ``now``: resend when due (:meth:`poll`; the
        adapter flushes after every step), then how long to wait for events [s] -- None when
        the request has expired (no answer after its last attempt), 0 once answered."""
        if self.answer is not None:
            return 0.0
        if not self.poll(now) and self.expired(now):
            return None
        return self.wait_s(now)

    def wait_s(self, now: float) -> float:
        """Time left in the attempt in flight [s]."""
        return max(0.0, self._deadline - now)
