"""Force/torque to PWM-duty allocation of the quadrotor (Q2 §2.3.4)."""
