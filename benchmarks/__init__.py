"""Measurements of fmurig's speed, printed as ratios measured in one run (`python -m benchmarks`)."""
