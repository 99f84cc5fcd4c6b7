"""Vision sensor with a rectangular field of view (P3.1–3.4)."""
