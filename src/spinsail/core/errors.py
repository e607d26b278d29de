"""The one exception type for bad input, shared by every stage.

The CLI turns an :class:`InputError` into a one-line message and exit code 2.
Its text must name the file, row or field at fault and say what to do.
"""


class InputError(ValueError):
    """Input that breaks a documented contract (file, mapping, config, option)."""
