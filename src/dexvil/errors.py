"""dexvil's own error types: each carries one sentence naming the problem and the fix."""


class DexvilError(Exception):
    """Base of the errors the CLI reports as one line, without a traceback."""
