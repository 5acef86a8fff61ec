"""Benchmarks of every stage, ``python -m src.cli bench <name>``: each prints a table, then
one JSON object on its last line. ``render`` and ``expert`` (kitchen), ``sampler`` and
``subgoal_nets`` (diffusion), ``env`` (envs), ``train``, ``precision`` and ``sac_update``
(rl). They measure; no other stage imports them, so they cannot change what a run
learns (``src.rl.records.fingerprint`` leaves them out)."""
