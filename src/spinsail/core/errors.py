"""The one exception type for bad input, shared by every stage.

The CLI turns an :class:`InputError` into a one-line message and exit code 2.
Its text must name the file, row or field at fault and say what to do.
"""


class InputError(ValueError):
    """Input that breaks a documented contract (file, mapping, config, option).

    Its message is one line that names the file, row or key at fault and says what to do;
    the command line prints it and exits with code 2. It is a :class:`ValueError`.

    Examples
    --------
    >>> import spinsail
    >>> try:
    ...     spinsail.load_config("no/such/craft.toml")
    ... except spinsail.InputError as exc:
    ...     print(exc)
    no/such/craft.toml: no such config file; check the path
    """
