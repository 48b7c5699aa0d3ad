"""``python -m gpcpid.cli``: the command line."""

from gpcpid.cli.root import main

main()
