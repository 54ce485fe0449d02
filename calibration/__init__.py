"""Design of experiments and response-surface calibration driven through the envs (a later step)."""

__all__: list[str] = []
