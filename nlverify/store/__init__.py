"""The SQLite results store (sqlite-utils, WAL, one transaction per run)."""
