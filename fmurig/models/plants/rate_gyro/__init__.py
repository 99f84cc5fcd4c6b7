"""Single-axis rate gyro (docs/signals_and_sensors.md, errors P3.55–3.58)."""
