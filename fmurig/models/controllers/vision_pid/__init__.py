"""Type 1 architecture: vision-only PID (P3.8–3.11)."""
