"""Prescribed scalar signal FMU for references and disturbances (SPEC §1–§2)."""
