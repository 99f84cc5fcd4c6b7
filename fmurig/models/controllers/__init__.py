"""Control laws of fmurig (plain Python, no numpy) plus their FMU classes."""
