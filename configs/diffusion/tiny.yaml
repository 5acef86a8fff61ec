# Tests and smoke runs: a 32 px, 0.2 M-parameter network that fits in seconds on a CPU.
# Same code paths as the paper preset (attention level, EMA, sampled validation).
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  precision: 32
  max_steps: 20
  gradient_clip_val: 1.0
  log_every_n_steps: 1
  num_sanity_val_steps: 0
  enable_model_summary: false
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/diffusion
      name: tiny
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/diffusion/tiny/checkpoints
        filename: "epoch={epoch}-step={step}-psnr={val/psnr:.2f}"
        auto_insert_metric_name: false
        monitor: val/psnr
        mode: max
        save_top_k: 1
    # last.ckpt every epoch, for --ckpt_path last (why a second callback: cpu.yaml).
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: *checkpoints
        filename: last
        monitor: null
        save_top_k: 1
        save_on_train_epoch_end: true
        enable_version_counter: false
model:
  net:
    class_path: src.diffusion.unet.ConditionalUNet
    init_args:
      sample_size: 32
      block_out_channels: [16, 32]
      down_block_types: [DownBlock2D, AttnDownBlock2D]
      up_block_types: [AttnUpBlock2D, UpBlock2D]
      layers_per_block: 1
      attention_head_dim: 8
      norm_num_groups: 8
      dropout: 0.0
      time_embedding_dim: 64
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 1.0e-3
  ema_decay: 0.99
  eval_sampler: ddim
  eval_steps: 4
  eval_samples: 4
  image_every_n_epochs: 1
  image_samples: 4
data:
  class_path: src.data.FramePairDataModule
  init_args:
    num_episodes: 1
    image_size: 32
    batch_size: 4
