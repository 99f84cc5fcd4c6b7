"""Prescribed scalar signal FMU for references and disturbances (docs/signals_and_sensors.md)."""
