"""Errors a user can act on: the CLI prints them in one line and exits with code 2."""

from __future__ import annotations


class UserError(Exception):
    """Bad input from the user (a file, a flag): shown without a traceback, exit code 2."""

    exit_code = 2


class MissionFileError(UserError):
    """A mission file that cannot be read or does not satisfy the schema."""

    def __init__(self, path: str, message: str, field: str | None = None, line: int | None = None):
        self.path = path
        self.field = field
        self.line = line
        self.reason = message
        where = path if line is None else f"{path}:{line}"
        what = f"field '{field}': {message}" if field else message
        super().__init__(f"{where}: {what}")
