"""The pan-tilt gimbal: two DC motors on a moving base (SPEC §3)."""
