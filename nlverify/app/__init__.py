"""The application layer: one module per command, each called once from the CLI (nlverify/cli/)."""
