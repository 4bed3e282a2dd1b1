"""The launcher's lifeline: a child process that stops when the process that started it is
gone, whatever ended it (an exception, SIGTERM, SIGINT or an uncatchable SIGKILL).

``f16-gcs run --launch`` starts ``f16-sitl serve`` and ``f16-autopilot`` with
:data:`FLAG` and a pipe on their standard input whose write end only the launcher holds (it
never writes to it; the pipe is close-on-exec, so no other child inherits that end). When the
launcher exits, however it exits, the kernel closes the write end and the child's ``read``
returns end of file. The child then stops as the launcher's own stop asks it to: SIGTERM to
itself (the clean stop: logs closed, the final status line; during start-up the default
action or the autopilot's start-up handler), and ``os._exit`` :data:`STOP_GRACE_S` later if
it is somehow still alive.

Why a pipe (the alternatives considered):

- ``PR_SET_PDEATHSIG`` (Linux ``prctl``): Linux only; it fires when the *thread* that forked
  the child ends, not the process; set in ``preexec_fn`` it runs between fork and exec in a
  parent with threads (the launcher's stderr readers), which Python documents as unsafe; set
  at child start it needs a ``getppid()`` check to catch a parent that died before. End of
  file on a pipe has no race to close: if the launcher died before the child looks, the end
  of file is already there when it does.
- a watchdog on the launcher's control link (no hold or command for N s of wall time) or a
  held plant's maximum hold time: the launcher is legitimately silent while a command waits
  for its ACK or the autopilot loads its laws (tens of seconds with a cold cache on a loaded
  machine), so a timeout that never fires by mistake leaves an orphan alive that long, and
  it is a wall-clock rule in processes whose decisions are otherwise simulation time only.
  The pipe involves no timing at all.

The reader is a daemon thread blocked in ``os.read`` (the GIL released): nothing per step,
and no descriptor added to the plant's ``select()`` loop. Off by default: without
:data:`FLAG` standard input is never read.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time

__all__ = ["EXIT_STUCK", "FLAG", "STOP_GRACE_S", "stop_on_stdin_eof"]

FLAG = "--stop-on-stdin-eof"
"""The command-line flag of both processes that turns the lifeline on."""

STOP_GRACE_S = 10.0
"""Wall time between the SIGTERM and ``os._exit`` [s] (liveness only: the clean stop takes
milliseconds)."""

EXIT_STUCK = 1
"""Exit status when the clean stop did not end the process within :data:`STOP_GRACE_S`."""

READ_SIZE = 4096


def stop_on_stdin_eof(prog: str, fd: int = 0, grace_s: float = STOP_GRACE_S
                      ) -> threading.Thread:
    """Start the lifeline: a daemon thread that reads ``fd`` (standard input) until end of
    file, says so on stderr as ``{prog}: ...``, sends this process SIGTERM, and after
    ``grace_s`` exits it with :data:`EXIT_STUCK`. Anything read is dropped."""
    t = threading.Thread(target=_watch, args=(prog, fd, grace_s), name="stdin-lifeline",
                         daemon=True)
    t.start()
    return t


def _watch(prog: str, fd: int, grace_s: float) -> None:
    with contextlib.suppress(OSError):  # a broken descriptor: gone as surely as at EOF
        while os.read(fd, READ_SIZE):
            pass
    _say(f"{prog}: standard input closed (the process that started it is gone): stopping")
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(grace_s)
    _say(f"{prog}: still running {grace_s:g} s after SIGTERM: exiting")
    os._exit(EXIT_STUCK)


def _say(text: str) -> None:
    """``text`` on stderr; when stderr is a pipe whose reader died with the parent (EPIPE),
    stderr becomes ``/dev/null`` so that the clean stop's own lines cannot fail on it."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        with contextlib.suppress(OSError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
            os.close(devnull)
