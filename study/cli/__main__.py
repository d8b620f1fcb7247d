"""``python -m study.cli`` runs the ``haru`` command."""

from study.cli import main

main()
