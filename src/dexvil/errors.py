"""dexvil's own error types: each carries one sentence naming the problem and the fix."""


class DexvilError(Exception):
    """Base of the errors the CLI reports as one line, without a traceback."""


class WorkerError(DexvilError):
    """A worker could not start, or a job failed twice (local processes or Ray actors alike)."""


class JobsFailed(WorkerError):
    """Jobs run with `keep_going` failed twice while the others finished; the message names each."""


class UnknownExecutor(DexvilError, ValueError):
    """An executor name (an argument or $DEXVIL_EXECUTOR) that is neither local nor ray."""
