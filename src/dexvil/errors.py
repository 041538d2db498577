"""dexvil's own error types: each carries one sentence naming the problem and the fix."""


class DexvilError(Exception):
    """Base of the errors the CLI reports as one line, without a traceback."""


class WorkerError(DexvilError):
    """A worker could not start, or a job failed twice (local processes or Ray actors alike)."""
