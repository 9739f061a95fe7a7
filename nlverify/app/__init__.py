"""The application layer: one module per command; ``cli.py`` only parses and renders."""
