"""``python -m cmcfit`` runs the command-line tool."""

from cmcfit.cli import main

main()
