"""``python -m spinsail``: the same as the ``spinsail`` command."""

from spinsail.pipeline.cli import entry

if __name__ == "__main__":
    entry()
