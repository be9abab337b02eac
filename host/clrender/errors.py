"""The one error type users see: a message that names the file and the key."""


class ClrenderError(Exception):
    """A user-facing failure, printed by the CLI as one line."""

    def __init__(self, message, path=None, key=None):
        self.path = None if path is None else str(path)
        self.key = key
        self.detail = message
        where = ": ".join(part for part in (self.path, key) if part)
        super().__init__(f"{where}: {message}" if where else message)
