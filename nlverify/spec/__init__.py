"""The spec format: safe YAML loading with line marks, pydantic models, validation."""
