"""The application layer: one module per command, each called once from cli.py."""
