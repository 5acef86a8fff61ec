# Tests and smoke runs of every encoder objective: 32 px frames, two levels of 8 and 16
# channels, d = 8, three optimizer steps: seconds on a CPU, and the same code paths as
# the real presets (the segment data, EMA, validation, best and last checkpoints): one
# epoch cut to 3 training batches, so that it ends, validates and checkpoints.
# Tests choose the objective with --model.objective and the dataset with
# --data.dataset_id; four episodes split 2 / 1 / 1, so every split has one.
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  precision: 32-true
  max_epochs: 1
  limit_train_batches: 3
  log_every_n_steps: 1
  num_sanity_val_steps: 0
  enable_model_summary: false
  enable_progress_bar: false
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/encoder
      name: tiny
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/encoder/tiny/checkpoints
        filename: "epoch={epoch}-step={step}-loss={val/loss:.4f}"
        auto_insert_metric_name: false
        monitor: val/loss
        mode: min
        save_top_k: 1
    # last.ckpt every epoch, for --ckpt_path last (why a second callback: ae.yaml).
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: *checkpoints
        filename: last
        monitor: null
        save_top_k: 1
        save_on_train_epoch_end: true
        enable_version_counter: false
model:
  class_path: src.encoder.module.FrameEncoder
  init_args:
    objective: autoencoder
    image_size: 32
    latent_dim: 8
    channels: [8, 16]
    norm_groups: 4
    negatives: 1
    # A short EMA: three steps must move the exported weights.
    ema_decay: 0.5
data:
  class_path: src.encoder.data.EncoderFrameDataModule
  init_args:
    dataset_id: dreamer/kitchen-expert-v1
    k: 5
    num_episodes: 4
    val_fraction: 0.25
    test_fraction: 0.25
    image_size: 32
    batch_size: 4
