"""User-facing errors: the CLI prints their message as one line and exits with status 2."""


class ShapeGradingError(Exception):
    """Bad input or a failed step, with a message that names the file or entry at fault."""
