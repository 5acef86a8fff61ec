"""Studies over training runs: ``sweep`` (variant × seed trials on Ray Tune, then the
results: ``sweep_config``, ``trials``, ``results``, ``attempts``), ``compare`` (IQM curves
and tables with exact bootstrap intervals and verdicts: ``curves``, ``stats``,
``summary``, ``figure``), ``replicate`` (a committed run rerun row for row),
``code_versions`` (the learning code of runs from before fingerprints, from git),
``tensorboard_export``. A study reads runs; no training code imports it, so it cannot
change what a run learns (``src.rl.records.fingerprint`` leaves it out)."""
