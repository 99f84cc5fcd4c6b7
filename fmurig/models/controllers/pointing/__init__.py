"""Type 2 outer loop: set-points that point the optical axis at the target (P3.12–3.30)."""
