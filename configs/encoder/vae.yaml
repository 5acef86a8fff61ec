# Candidate "beta_vae": the autoencoder of ae.yaml made a β-VAE, as RIG (Nair et al.,
# 2018) encodes goal images: z is the mean of q(z | frame), and the KL term pulls the
# codes toward N(0, I), so that Euclidean distance in z is on a common scale and smooth
# between frames, where a plain autoencoder's latent scale is arbitrary.
#
# Why these choices (everything else as ae.yaml, for a like-for-like comparison):
# - beta 0.02: the loss is (Σ squared error + β KL) per frame, so β = 2σ², the negative
#   ELBO of a Gaussian decoder of standard deviation σ = 0.1 (about 13 of 255 gray
#   levels) on frames in [-1, 1]. β = 1 would be σ ≈ 0.7: a decoder told that almost all
#   of the frame is noise, whose codes would drop the small objects (switch, knobs) the
#   tasks move.
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  # float32: bf16 autocast is emulated on CPUs without bfloat16 units (AVX2), and far
  # slower there (src/utils/precision.py); these networks are small enough for fp32.
  precision: 32-true
  max_epochs: 1000
  max_steps: 4000
  max_time: "00:01:45:00"
  gradient_clip_val: 1.0
  check_val_every_n_epoch: 1
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/encoder
      name: vae
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/encoder/vae/checkpoints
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
    objective: autoencoder
    beta: 0.02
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
