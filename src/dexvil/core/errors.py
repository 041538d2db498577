"""dexvil's own error types: each carries one sentence naming the problem and the fix.

The CLI prints these as one line (exit 2). Anything else that escapes is a bug and keeps its traceback.
"""


class DexvilError(Exception):
    """Base of the errors the CLI reports as one line, without a traceback."""


class ConfigError(DexvilError, ValueError):
    """An option, name or combination of settings that cannot work (a ValueError to library callers)."""


class WorkerError(DexvilError):
    """A worker could not start, or a job failed twice (local processes or Ray actors alike)."""


class MissingFileError(DexvilError, FileNotFoundError):
    """A file or folder the command needs is not there (a FileNotFoundError to library callers)."""


class JobsFailed(WorkerError):
    """Jobs run with `keep_going` failed twice while the others finished; the message names each."""


class UnknownExecutor(ConfigError):
    """An executor name (an argument or $DEXVIL_EXECUTOR) that is neither local nor ray."""


class CorruptFileError(DexvilError):
    """A file dexvil wrote (config, metrics, results) that no longer parses."""


class DatasetError(DexvilError):
    """A dataset file is unreadable, or does not fit what was asked of it."""
