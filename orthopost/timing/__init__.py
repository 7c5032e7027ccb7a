"""orthopost.timing (see docs/architecture.md)."""
