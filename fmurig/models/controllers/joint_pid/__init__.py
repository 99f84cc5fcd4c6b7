"""Type 2 inner loop: joint-angle PID (P3.31–3.34)."""
