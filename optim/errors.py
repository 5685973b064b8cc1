"""The optimisers' own error: a problem or argument they refuse, named in the message."""

from __future__ import annotations


class OptimError(ValueError):
    """The optimisers refuse this problem or argument.

    The message starts with the argument or field it names, in backticks. Numerical trouble
    during a search is not raised but reported in the result's status and message.
    """
