"""Motor allocation of Q2 §2.3.4: with F* = k1·δ*, τ* = k2·δ*,

    F  = k1·(δf + δr + δb + δl)
    τφ = ℓ·k1·(δl − δr)
    τθ = ℓ·k1·(δf − δb)
    τψ = k2·(δr + δl − δf − δb)

The thesis's matrix prints +ℓ·k1 for δb in the τθ row, contradicting its own τθ equation;
the equation is used (docs/quadrotor_plants.md). Its inverse δ = M⁻¹·[F, τφ, τθ, τψ], written out below,
then clipped to [0, 1].
"""


def clip_duty(d):
    return 0.0 if d < 0.0 else 1.0 if d > 1.0 else d


def duties(F, tau_phi, tau_theta, tau_psi, k1, k2, ell):
    """(δf, δr, δb, δl) before clipping."""
    s, c = F / k1, tau_psi / k2
    a, b = tau_phi / (ell * k1), tau_theta / (ell * k1)
    return ((s - c) / 4 + b / 2, (s + c) / 4 - a / 2, (s - c) / 4 - b / 2, (s + c) / 4 + a / 2)


def forces_and_torques(delta, k1, k2, ell):
    """[F, τφ, τθ, τψ] of duties (δf, δr, δb, δl) clipped to [0, 1]."""
    f, r, b, l = (clip_duty(d) for d in delta)
    return (k1 * (f + r + b + l), ell * k1 * (l - r), ell * k1 * (f - b), k2 * (r + l - f - b))
