"""``python -m aacas.cli``: the command line."""

from aacas.cli import main

main()
