"""Identified roll/pitch model of the quadrotor rig (Q6.6)."""
