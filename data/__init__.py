"""The bundled example data, installed as the package ``spinsail.data`` (pyproject.toml's package-dir).

``ikaros/`` is the IKAROS campaign with its SURROGATE telemetry; ``spinsail example ikaros DIR``
writes it, with the craft and scenario configs, into a folder of the user's. The file makes the
folder a regular package, so that ``importlib.resources`` finds it in an editable install too.
"""
