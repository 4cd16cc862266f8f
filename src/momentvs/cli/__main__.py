"""``python -m momentvs.cli``: the ``momentvs`` command."""

from momentvs.cli import app

app()
