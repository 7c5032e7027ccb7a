"""orthopost.checks (see docs/architecture.md)."""
