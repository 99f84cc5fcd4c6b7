"""Single-axis discrete attitude PID (Q4.14–4.25)."""
