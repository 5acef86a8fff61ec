# Candidate "time_contrastive": the encoder of ae.yaml trained by VIP's objective (Ma et
# al., 2023) on segments of the expert's training episodes: V(o; g) = -|φ(o) - φ(g)| is
# trained as the value of reaching goal frame g with reward -1 a step, so the latent
# distance to a goal frame falls as the expert approaches it, which is what the
# ranking of bench encoder measures and the shaped reward pays for.
#
# Why these choices (the network, data and optimizer as ae.yaml):
# - gamma 0.98: VIP's discount; distances then span up to 1 / (1 - γ) = 50 units, a
#   horizon of about 50 expert steps.
# - negatives 3: three shufflings of each batch add the TD term of frames from other
#   segments (other episodes and times) against each goal, so that the distance is
#   also large to frames that are not on the way to it.
# - max_steps 2,500 (≈ 8 epochs): a step encodes four frames per segment (start, t,
#   t + 1, goal), about twice an autoencoder step's work, so fewer steps fit the same
#   wall time.
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  # float32: bf16 autocast is emulated on CPUs without bfloat16 units (AVX2), and far
  # slower there (src/utils/precision.py); these networks are small enough for fp32.
  precision: 32-true
  max_epochs: 1000
  max_steps: 2500
  max_time: "00:01:45:00"
  gradient_clip_val: 1.0
  check_val_every_n_epoch: 1
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/encoder
      name: tcn
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/encoder/tcn/checkpoints
        filename: "epoch={epoch}-step={step}-loss={val/loss:.4f}"
        auto_insert_metric_name: false
        monitor: val/loss
        mode: min
        save_top_k: 1
    # Lightning refreshes the best callback's last.ckpt only when a new best is saved;
    # this one rewrites last.ckpt every epoch, so --ckpt_path last resumes from the
    # latest epoch (as configs/diffusion/cpu.yaml does).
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
    objective: time_contrastive
    gamma: 0.98
    negatives: 3
    image_size: 64
    # d: 64 in every preset, so that the candidates compare at one size (32-128 is the
    # range the issue asks for: --model.latent_dim 32 or 128).
    latent_dim: 64
    # The 64 px encoder of World Models and Dreamer (Ha & Schmidhuber 2018; Hafner et
    # al. 2020): four 4x4 stride-2 levels of 32-256 channels, 0.09 GFLOP a frame
    # (torch.utils.flop_counter), so that φ costs a small fraction of the dream itself.
    channels: [32, 64, 128, 256]
    norm_groups: 8
    optimizer:
      class_path: torch.optim.AdamW
      init_args:
        lr: 3.0e-4
    # EMA over ~200 steps (under one epoch of ≈300): smooths the minibatch noise of the
    # last steps without lagging behind a short run; the export takes these weights.
    ema_decay: 0.995
data:
  class_path: src.encoder.data.EncoderFrameDataModule
  init_args:
    # The subgoal model's frames and split (configs/diffusion/cpu.yaml): the same cache
    # file, and the same 6 test episodes held out from both, which bench encoder scores.
    dataset_id: dreamer/kitchen-expert-v1
    k: 5
    num_episodes: null
    val_fraction: 0.1
    test_fraction: 0.1
    split_seed: 0
    image_size: 64
    batch_size: 32
    num_workers: 0
