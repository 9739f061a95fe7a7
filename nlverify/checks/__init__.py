"""Checks: one interface, one registry; ``nlverify check`` runs the registry."""
