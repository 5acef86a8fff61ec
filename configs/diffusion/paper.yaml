# The paper's run: 120x120 grayscale pairs (k = 5) from the first 5 episodes, the
# 1.8 M-parameter UNet, DDPM T = 1000 with linear betas 1e-4 -> 0.02, AdamW lr 1e-4,
# batch 2, 100 epochs. Sized for a GPU: on 2 CPU cores it would take days. The paper's
# data was D4RL/kitchen/complete-v2: where it is in the local Minari store, pass
# --data.init_args.dataset_id D4RL/kitchen/complete-v2.
# bf16-mixed suits CUDA (Ampere or newer) and CPUs; on Apple MPS pass
# --trainer.precision 16-mixed. Several GPUs: --trainer.devices N (strategy ddp).
seed_everything: 0
trainer:
  accelerator: auto
  devices: auto
  strategy: auto
  precision: bf16-mixed
  max_epochs: 100
  gradient_clip_val: 1.0
  check_val_every_n_epoch: 1
  log_every_n_steps: 50
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/diffusion
      name: paper
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/diffusion/paper/checkpoints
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
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
      init_args:
        logging_interval: epoch
model:
  net:
    class_path: src.diffusion.unet.ConditionalUNet
    init_args:
      sample_size: 120
      image_channels: 1
      block_out_channels: [32, 64, 96]
      down_block_types: [DownBlock2D, DownBlock2D, AttnDownBlock2D]
      up_block_types: [AttnUpBlock2D, UpBlock2D, UpBlock2D]
      layers_per_block: 1
      mid_block_attention: true
      attention_head_dim: 12
      norm_num_groups: 32
      dropout: 0.1
      time_embedding_dim: 128
  num_train_timesteps: 1000
  beta_start: 1.0e-4
  beta_end: 0.02
  beta_schedule: linear
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 1.0e-4
  ema_decay: 0.999
  eval_sampler: ddim
  eval_steps: 10
  eval_samples: 32
  image_every_n_epochs: 5
  image_samples: 8
data:
  class_path: src.data.FramePairDataModule
  init_args:
    dataset_id: dreamer/kitchen-expert-v1
    k: 5
    num_episodes: 5
    image_size: 120
    batch_size: 2
    num_workers: 2
    pin_memory: true
