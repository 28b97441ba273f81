"""The command line's one error type: a message naming the option at fault."""

from __future__ import annotations


class CLIError(Exception):
    """A bad command-line value; ``str()`` reads ``argument --opt: what is wrong``.

    ``option`` is ``None`` for errors that no single option caused (a power flow that diverges)."""

    def __init__(self, option: str | None, message: str):
        super().__init__(message)
        self.option = option
        self.message = message

    def __str__(self) -> str:
        return f"argument {self.option}: {self.message}" if self.option else self.message
