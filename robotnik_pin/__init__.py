"""robotnik_pin."""
