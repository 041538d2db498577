"""The one retry policy of dexvil's schedulers: a failed job is retried once; its second failure is final.

Local worker processes (`workers`), Ray actors (`ray_workers`) and sweeps of runs on Ray
(`reproduce`) all report a first failure the same way and decide with `RetryOnce`.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable


class RetryOnce:
    """Remembers each key's first failure."""

    def __init__(self, key_name: str, report: Callable[[str], None], label: Callable[[Hashable], str] = str) -> None:
        self.key_name = key_name
        self._report = report
        self._label = label
        self._first: dict[Hashable, str] = {}

    def may_retry(self, key: Hashable, reason: str) -> bool:
        """Record that `key` failed: True (and reported) the first time, False the second."""
        if key in self._first:
            return False
        self._first[key] = reason
        self._report(f"{self.key_name} {self._label(key)} failed ({reason}); retrying it once")
        return True

    def failed_twice(self, key: Hashable, reason: str) -> str:
        """What to say of a key that failed twice: both reasons."""
        return f"{self.key_name.capitalize()} {self._label(key)} failed twice: {self._first[key]}; then: {reason}."
