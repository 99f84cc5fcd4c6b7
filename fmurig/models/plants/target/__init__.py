"""Prescribed target point in frame G (P3.6)."""
