# The cpu preset without the task condition, trained on the same data for the same
# budget: the baseline that shows what conditioning on the task costs or buys.
#   python -m src.cli fit --config configs/diffusion/cpu.yaml \
#       --config configs/diffusion/cpu_unconditioned.yaml
# Only what differs from cpu.yaml: no task vocabulary, its own run directory. A later
# --config merges into the earlier one: the logger keeps cpu.yaml's class and save_dir,
# and each callback (same class, same position in the list) keeps cpu.yaml's settings
# but its dirpath.
trainer:
  logger:
    init_args:
      name: cpu_unconditioned
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/diffusion/cpu_unconditioned/checkpoints
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: *checkpoints
model:
  net:
    init_args:
      task_vocabulary: null
