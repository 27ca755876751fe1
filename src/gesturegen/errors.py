"""User-facing errors: the CLI prints them as one line and exits with code 2."""


class UserError(Exception):
    """Bad input from the user (file, value, format). The message names the file and problem."""


def one_line(text: object, limit: int = 240) -> str:
    """``text`` as one line for a :class:`UserError` message: whitespace runs (newlines
    included) become one space, and the text is cut to ``limit`` characters."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."
