"""Protocol errors name the file and the field."""

from __future__ import annotations


class ProtocolError(ValueError):
    """A suite, submission or policy breaks the protocol; the message names the file/submission and the field."""


class BudgetExceeded(RuntimeError):
    """A method stepped the training environment past its budget."""
