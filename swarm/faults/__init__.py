"""Fault injection: link impairments, process faults, sensor faults (STYLE.md 4: composable
transforms, never flags inside the dynamics)."""
