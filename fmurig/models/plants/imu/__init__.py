"""Accelerometer and gyro through the annex's ADC model (QA.11–A.13, A.25–A.26)."""
