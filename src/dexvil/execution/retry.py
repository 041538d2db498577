"""The one retry policy of dexvil's executors: a failed job is retried once; its second failure is final.

Local worker processes (`workers`) and Ray actors (`ray_workers`) report a first failure the same way and
decide with `RetryOnce`. A second failure stops the run at once, or, with `keep_going` (a sweep of runs), lets
the others finish and is named at the end.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

from dexvil.core.errors import JobsFailed, WorkerError


class RetryOnce:
    """Remembers each key's first failure, and with `keep_going` the keys that failed twice.

    `report` gets each first failure as one sentence (and a backend's other notices, such as a lost worker).
    """

    def __init__(self, key_name: str, report: Callable[[str], None], label: Callable[[Hashable], str] = str,
                 keep_going: bool = False) -> None:
        self.key_name = key_name
        self.report = report
        self._label = label
        self._keep_going = keep_going
        self._first: dict[Hashable, str] = {}
        self._failed: list[str] = []

    def failed(self, key: Hashable, reason: str) -> bool:
        """Record that `key` failed: True (and reported) the first time, so run it once more.

        The second time raise `WorkerError` with both reasons, or with `keep_going` remember them and return False.
        """
        if key not in self._first:
            self._first[key] = reason
            self.report(f"{self.key_name} {self._label(key)} failed ({reason}); retrying it once")
            return True
        message = f"{self.key_name.capitalize()} {self._label(key)} failed twice: {self._first[key]}; then: {reason}."
        if not self._keep_going:
            raise WorkerError(message)
        self._failed.append(message)
        return False

    def finish(self) -> None:
        """Once every key is done: raise `JobsFailed` naming the keys that failed twice, if any."""
        if self._failed:
            raise JobsFailed(f"{len(self._failed)} {self.key_name}(s) failed: {' '.join(self._failed)}")
