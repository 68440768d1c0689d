"""Errors that are the user's to fix.

The CLI prints a :class:`UserError` as one line and exits non-zero; anything
else is a bug in ecompass and keeps its traceback.
"""


class UserError(Exception):
    """A problem with the user's input: a file, a row, a field or an option.

    The message must name the file (and row or field where there is one) and
    say what to do about it.
    """
