"""Angular errors seen by the vision sensor (P3.1–3.4).

With the line of sight los = (dx, dy, dz) of the target from b in frame 2 (P3.1),
the target is out of view when (P3.2)

    dy ≤ 0   or   |dz|/|dy| > tan ρ_el   or   |dx|/|dy| > tan ρ_az

and then e_az = e_el = 0. Otherwise e_az = atan(dx/dy) (P3.3), e_el = atan(dz/dy)
(P3.4).
"""
import math


def in_field_of_view(los, rho_az, rho_el):
    """The negation of P3.2."""
    dx, dy, dz = los
    if dy <= 0.0:
        return False
    return abs(dz) / abs(dy) <= math.tan(rho_el) and abs(dx) / abs(dy) <= math.tan(rho_az)


def angular_errors(los, rho_az, rho_el):
    """(e_az, e_el, in_view) of P3.2–3.4, before sensor errors."""
    if not in_field_of_view(los, rho_az, rho_el):
        return 0.0, 0.0, False
    dx, dy, dz = los
    return math.atan(dx / dy), math.atan(dz / dy), True
