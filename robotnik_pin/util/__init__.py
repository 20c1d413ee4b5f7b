"""Shared foundations: validation rules, run-size limits, atomic file I/O, rotations."""
