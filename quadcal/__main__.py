"""`python -m quadcal` entry point."""

from quadcal.cli.main import main

main()
