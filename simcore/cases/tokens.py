"""The free-format field splitter shared by the PSS/E readers (RAW and DYR).

Fields are separated by commas or blanks; a quoted string (``'...'`` or ``"..."``) is one
field, quotes removed and blanks inside kept; an unquoted ``/`` ends the data of the line (the
rest is a comment; in a DYR file it also ends the record). An empty field between two commas
is ``None`` (RAW: "take the default"; the DYR reader drops them).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LineFields:
    """The fields of one line, whether an unquoted ``/`` ended it, and an unclosed quote."""

    fields: list[str | None]
    ended: bool
    open_quote: str | None  # the quote character still open at the end of the line, else None


def split_line(text: str) -> LineFields:
    """Split one line into fields (see the module docstring); a quote left open runs to the
    end of the line and is reported in ``open_quote``."""
    fields: list[str | None] = []
    token: list[str] = []
    have_token = False  # a token (possibly an empty quoted string) is being built
    since_comma = False  # a token was closed since the last comma
    quote: str | None = None
    ended = False
    for ch in text:
        if quote is not None:
            if ch == quote:
                quote = None
            else:
                token.append(ch)
            continue
        if ch in "'\"":
            quote, have_token = ch, True
        elif ch == "/":
            ended = True
            break
        elif ch == ",":
            if have_token:
                fields.append("".join(token))
            elif not since_comma:
                fields.append(None)
            token, have_token, since_comma = [], False, False
        elif ch.isspace():
            if have_token:
                fields.append("".join(token))
                token, have_token, since_comma = [], False, True
        else:
            token.append(ch)
            have_token = True
    if have_token:
        fields.append("".join(token))
    return LineFields(fields, ended, quote)


def split_record(text: str) -> list[str | None]:
    """The fields of one RAW line (:func:`split_line` without the end and quote flags)."""
    return split_line(text).fields
