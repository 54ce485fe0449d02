"""Design of experiments and response-surface calibration driven through the envs.

Modules: ``designs`` (screening, response-surface and steepest-ascent designs), ``analysis``
(screening ANOVA and response surfaces), ``campaign`` (runs designs through the vector env into
SQLite), ``pipeline`` (the study's campaign end to end), ``plots``, ``lab`` (the study's laboratory
formulas), ``study_tables`` and ``reanalysis`` (the study's published tables, re-analysed),
``fidelity`` (the study's published path as a benchmark), ``bayes`` (Bayesian calibration to a
measured angle), ``ray_runner`` (campaign batches as Ray tasks), ``cli`` (``warpdem calibrate``)
and ``standin`` (a known-response stand-in for the env, for dry runs and tests only).
"""

__all__: list[str] = []
