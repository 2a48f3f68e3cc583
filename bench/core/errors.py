"""The one exception type the CLI turns into a single line on stderr and exit code 2."""


class BenchError(Exception):
    """A user-facing error: bad input (unknown env or method, malformed demonstrations, bad config).

    The message must be one line that says what was wrong and, where possible, what would be right.
    """


def comma_list(arg: str, option: str) -> list[str]:
    """The items of a comma-separated option value, stripped; an empty item (`0,,1`, a trailing comma) is refused
    rather than dropped, since it is most often a name or number left out by mistake."""
    items = [item.strip() for item in arg.split(",")]
    if any(not item for item in items) and arg.strip():
        raise BenchError(f"{option} has an empty item in '{arg}': list the items with one comma between each")
    return [item for item in items if item]
