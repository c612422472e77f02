"""The command line: one module per command, plus the option types."""
