"""orthopost.cli (see docs/architecture.md)."""
