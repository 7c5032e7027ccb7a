"""orthopost.outputs (see docs/architecture.md)."""
