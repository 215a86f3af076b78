"""Subcommands of the `humdex` command line, one module each (see humdex.cli)."""
