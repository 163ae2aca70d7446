"""The one error type the pipeline raises for bad input.

Every boundary (CLI, HTTP, job runner) catches :class:`VisproError` and shows its message
as it is: the message must say what is wrong (which file, which frame, which marker) and,
where it helps, what to do about it.
"""


class VisproError(Exception):
    """Bad input or an impossible request; the message is meant for the user."""
