"""The one exception type the CLI turns into a single line on stderr and exit code 2."""


class BenchError(Exception):
    """A user-facing error: bad input (unknown env or method, malformed demonstrations, bad config).

    The message must be one line that says what was wrong and, where possible, what would be right.
    """
