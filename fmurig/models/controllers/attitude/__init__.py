"""Quadrotor attitude control, one axis: discrete PID (Q4 §4.5) and the Lyapunov law (Q5)."""
