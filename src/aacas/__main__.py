"""``python -m aacas``: the ``aacas`` command."""

from aacas.cli import main

main()
