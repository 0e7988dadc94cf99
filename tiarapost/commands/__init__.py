"""One module per CLI subcommand (see :mod:`tiarapost.cli`)."""
