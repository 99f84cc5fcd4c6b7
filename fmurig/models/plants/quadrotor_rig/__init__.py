"""The 3-DOF quadrotor test bench: the airframe on a cross joint at its centre (Q3.3)."""
