"""Single-axis Lyapunov attitude law (Q5.8–5.11)."""
