"""The pan-tilt gimbal: two DC motors on a moving base (docs/pantilt_dynamics.md)."""
