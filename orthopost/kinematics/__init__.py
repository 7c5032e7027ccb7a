"""orthopost.kinematics (see docs/architecture.md)."""
