"""The pointing correction (α', β') of P3.14–3.30.

From the camera's errors the target direction in frame 2 is (P3.14–3.16)

    ²n = (tan ê_az, 1, tan ê_el) / √(tan² ê_el + tan² ê_az + 1)

Turned into frame 1 with the measured β̄ (P3.17–3.20), α' = −atan(n_x1/n_y1) (P3.21).
With the yoke turned by α' (frame 1', P3.22–3.25) and the camera body at β̄ (frame 2',
P3.26–3.29), β' = atan(n_z2'/n_y2') (P3.30). Then α_d = ᾱ + α', β_d = β̄ + β'
(P3.12–3.13).

P3.25 as printed has tan(ê_az) in n_z'1; a rotation about z leaves the z component
unchanged, so it is n_z1 of P3.20 with tan(ê_el) — used here (docs/pantilt_control.md). The arctangents
are taken with atan2, equal to the thesis's atan wherever the denominators are positive.
"""
import math


def pointing_correction(e_az, e_el, beta):
    """(α', β') that turn the optical axis onto the target seen at (ê_az, ê_el)."""
    ta, te = math.tan(e_az), math.tan(e_el)
    norm = math.sqrt(te * te + ta * ta + 1.0)
    cb, sb = math.cos(beta), math.sin(beta)
    n_x1 = ta / norm                                  # P3.18
    n_y1 = (cb - te * sb) / norm                      # P3.19
    n_z1 = (sb + te * cb) / norm                      # P3.20
    alpha_prime = -math.atan2(n_x1, n_y1)             # P3.21
    ca, sa = math.cos(alpha_prime), math.sin(alpha_prime)
    n_y1p = -n_x1 * sa + n_y1 * ca                    # P3.24 (P3.23: n_x1' = 0)
    n_z1p = n_z1                                      # P3.25, corrected
    n_y2p = cb * n_y1p + sb * n_z1p                   # P3.28
    n_z2p = -sb * n_y1p + cb * n_z1p                  # P3.29
    return alpha_prime, math.atan2(n_z2p, n_y2p)      # P3.30
