"""The one exception type for bad user input: its message names the file, row or field."""


class InputError(ValueError):
    """Bad user input (a file, a table row, a field, an option). The message says what was
    expected; the CLI prints it on one line and exits with status 2."""
