"""The one signal helper of the project's processes: SIGTERM and SIGINT set a stop event.

Every long-running process (the daemon, the leader, the relay, the router, the fleet launcher, the SITL)
loops until its event is set, then leaves through its own ``finally``/``with`` blocks: neutral commands,
overrides released, sessions and files closed. Outside the main thread (tests that run a service in a
thread) the signals are left alone and the caller sets the event itself.
"""

from __future__ import annotations

import signal
import threading


def stop_on_signals(stop: threading.Event | None = None, interrupt: bool = False) -> threading.Event:
    """Make SIGTERM and SIGINT set ``stop`` (a new event if None); returns it. With ``interrupt`` the
    handler also raises KeyboardInterrupt in the main thread, for a process whose work blocks (the fleet
    launcher judging a run) and must stop at once all the same."""
    stop = stop if stop is not None else threading.Event()

    def handler(*_):
        stop.set()
        if interrupt:
            raise KeyboardInterrupt

    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            signal.signal(sig, handler)
        except ValueError:   # not the main thread
            pass
    return stop
