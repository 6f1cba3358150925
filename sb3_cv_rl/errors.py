"""The one exception type for mistakes a user can fix (bad id, flag, key, value or file)."""


class UsageError(ValueError):
    """A problem in the user's input. The CLI prints its message on one line and exits 2."""
