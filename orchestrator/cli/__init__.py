"""The command line: one module a subcommand, on the layers below."""
