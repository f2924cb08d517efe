"""Residual statistics and the one-pass, blocked array passes beneath them."""
