"""Gymnasium environments around warpdem simulations (built in a later step: the angle-of-repose env)."""

__all__: list[str] = []
