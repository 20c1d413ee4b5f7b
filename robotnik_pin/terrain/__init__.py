"""The ground: one Terrain interface for contacts and views; planes and the thin-disc contact."""
