"""Fault injection: link impairments, process faults, sensor faults (composable
transforms, never flags inside the dynamics: docs/decisions.md, "Faults are transforms")."""
