"""The launcher's two child processes (``f16-gcs run --launch``): start, start-up lines,
stderr, stop -- and the lifeline that stops them when the launcher itself dies.

Each child (:class:`ChildProcess`) is started in a session of its own (a Ctrl-C in the
terminal reaches the launcher only, which stops the children in order: SIGTERM, wait, SIGKILL
as a last resort) with a pipe on its standard input whose write end the launcher holds until
it stops the child; the launcher gives both processes :data:`autopilot.protocol.lifeline.FLAG`
(``_plant_argv``, ``_autopilot_argv``): when the launcher dies without stopping them
(SIGKILL, a crash), the kernel closes that end and each child stops itself
(:mod:`autopilot.protocol.lifeline`, where the choice of a pipe is explained).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import threading
import time
from collections.abc import Iterable

__all__ = ["LISTENING", "ChildProcess", "LaunchError", "read_listening"]


class LaunchError(RuntimeError):
    """A process did not start, a port was taken, a wait timed out."""


LISTENING = re.compile(r"listening on ([0-9.]+):(\d+)")
"""``f16-sitl serve``'s start-up line on stderr (group 1: host, group 2: port)."""


def read_listening(lines: Iterable[str]) -> tuple[str, int]:
    """The address in the plant's start-up line, reading ``lines`` (its stderr, a line
    iterator) up to it; :class:`LaunchError` when they end first. THE wait for a plant's port
    of the launcher, the benchmarks and the tests (``ChildProcess.listening`` for a collected
    stderr; :data:`LISTENING` for a caller that collects lines its own way)."""
    seen: list[str] = []
    for line in lines:
        m = LISTENING.search(line)
        if m:
            return m.group(1), int(m.group(2))
        seen.append(line.rstrip("\n"))
    raise LaunchError("f16-sitl exited before it was listening:\n  " + "\n  ".join(seen[-8:]))


class ChildProcess:
    """A child process whose stderr is collected by a thread; its standard input is the
    lifeline's pipe (the launcher's end open until :meth:`stop`), so a child started with
    the lifeline flag stops when the launcher is gone."""

    def __init__(self, name: str, argv: list[str]) -> None:
        self.name = name
        self.lines: list[str] = []
        self._cond = threading.Condition()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, text=True, env=env,
                                  start_new_session=True)
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.p.stderr is not None
        for line in self.p.stderr:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_for(self, pattern: re.Pattern[str], timeout_s: float) -> re.Match[str]:
        deadline = time.monotonic() + timeout_s
        seen = 0
        with self._cond:
            while True:
                for line in self.lines[seen:]:
                    m = pattern.search(line)
                    if m:
                        return m
                seen = len(self.lines)
                if self.p.poll() is not None and not self._t.is_alive():
                    raise LaunchError(f"{self.name} exited with status {self.p.returncode} "
                                      f"before it was ready:\n  " + "\n  ".join(self.lines[-8:]))
                left = deadline - time.monotonic()
                if left <= 0:
                    raise LaunchError(f"{self.name} did not start within {timeout_s:g} s")
                self._cond.wait(min(left, 0.1))

    def listening(self, timeout_s: float) -> tuple[str, int]:
        """The plant's address from its start-up line (:data:`LISTENING`)."""
        m = self.wait_for(LISTENING, timeout_s)
        return m.group(1), int(m.group(2))

    def stop(self, timeout_s: float) -> int | None:
        """SIGTERM, wait, SIGKILL as a last resort; the exit status."""
        if self.p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    self.p.kill()
                self.p.wait()
        if self.p.stdin is not None:
            with contextlib.suppress(OSError):
                self.p.stdin.close()
        self._t.join(1.0)
        return self.p.returncode

    def tail(self, n: int = 6) -> str:
        return "\n  ".join(self.lines[-n:])
