"""World-side models (plant, wind, sensors, reference) and the world loop."""
