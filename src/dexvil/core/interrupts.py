"""Ctrl-C is never lost.

Python raises KeyboardInterrupt wherever the main thread is when SIGINT arrives. Inside a finalizer (a
`__del__`, a weakref callback, a C library's callback into Python) it cannot propagate: Python prints
"Exception ignored in …" and the job carries on as if Ctrl-C had not been pressed. `interrupts_kept()`
raises such a dropped KeyboardInterrupt again in the main thread a moment later, in ordinary code, where the
commands' handlers turn it into "interrupted: … rerun to resume".
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any


@contextlib.contextmanager
def interrupts_kept(delay: float = 0.01) -> Iterator[None]:
    """Within the block, a KeyboardInterrupt dropped by a finalizer is raised again `delay` s later.

    A redelivered interrupt that lands in a finalizer again is redelivered again. Other exceptions that
    Python cannot raise go to the previous `sys.unraisablehook`, as before.
    """
    dropped = threading.Event()
    lock = threading.Lock()
    stopped = False
    previous = sys.unraisablehook
    main = threading.main_thread().ident

    def hook(unraisable: Any) -> None:
        if issubclass(unraisable.exc_type, KeyboardInterrupt):
            dropped.set()  # nothing else here: a redelivered interrupt could land in this hook and be lost
        else:
            previous(unraisable)

    def redeliver() -> None:
        while dropped.wait() and not stopped:
            dropped.clear()
            time.sleep(delay)  # let the finalizer return first
            with lock:
                if stopped:
                    return
                # A real signal, not _thread.interrupt_main(): that one does not wake a blocking call.
                signal.pthread_kill(main, signal.SIGINT)

    sys.unraisablehook = hook
    threading.Thread(target=redeliver, name="dexvil-interrupts", daemon=True).start()
    try:
        yield
    finally:
        with lock:
            stopped = True
        dropped.set()
        sys.unraisablehook = previous
