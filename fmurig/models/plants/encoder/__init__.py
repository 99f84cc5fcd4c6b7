"""Incremental optical encoder (P3.59–3.61)."""
