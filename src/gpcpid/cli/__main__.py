"""``python -m gpcpid.cli``: the command line."""

from gpcpid.cli import main

main()
