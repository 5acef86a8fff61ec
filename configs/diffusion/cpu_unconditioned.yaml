# The cpu preset without the task condition, trained on the same data for the same
# budget: the baseline that shows what conditioning on the task costs or buys.
#   python -m src.cli fit --config configs/diffusion/cpu.yaml \
#       --config configs/diffusion/cpu_unconditioned.yaml
# Only what differs from cpu.yaml: no task vocabulary, its own run directory.
trainer:
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/diffusion
      name: cpu_unconditioned
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/diffusion/cpu_unconditioned/checkpoints
        filename: "epoch={epoch}-step={step}-psnr={val/psnr:.2f}"
        auto_insert_metric_name: false
        monitor: val/psnr
        mode: max
        save_top_k: 1
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/diffusion/cpu_unconditioned/checkpoints
        filename: last
        monitor: null
        save_top_k: 1
        save_on_train_epoch_end: true
        enable_version_counter: false
model:
  net:
    init_args:
      task_vocabulary: null
