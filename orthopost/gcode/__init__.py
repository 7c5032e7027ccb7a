"""orthopost.gcode (see docs/architecture.md)."""
