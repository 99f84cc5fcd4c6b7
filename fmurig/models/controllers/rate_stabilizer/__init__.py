"""Type 3 inner loop: rate stabilization with the gyros (P3.35–3.38)."""
