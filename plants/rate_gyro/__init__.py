"""Single-axis rate gyro (SPEC §4, errors P3.55–3.58)."""
