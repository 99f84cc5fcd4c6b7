"""Type 3 outer loop: Mamdani fuzzy pursuit of the target (P3.39–3.54, docs/fuzzy_pursuit.md)."""
