# Candidate "autoencoder": a plain convolutional autoencoder (β = 0) on the 64 px frames
# of the expert's training episodes; z is the bottleneck. The reconstruction baseline:
# what a latent learns from the frames alone, with no notion of time or task.
#
# Why these choices:
# - Every frame of the training episodes once an epoch (≈9,600: cpu.yaml's ≈9,400 pairs
#   plus k = 5 frames an episode), batch 32 (≈300 steps an epoch), AdamW 3e-4.
# - A fixed budget of optimizer steps (max_steps 4,000 ≈ 13 epochs), so that runs compare
#   at one budget whatever else the machine is doing; max_time 1 h 45 is a safety stop.
#   An autoencoder step encodes and decodes one frame per item: about half the work of a
#   time-contrastive step, hence more steps for about the same wall time.
# - To train longer: --ckpt_path last with a larger --trainer.max_steps.
# - On a machine whose cores are busy with other work, run with OMP_NUM_THREADS=1.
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
      name: ae
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/encoder/ae/checkpoints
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
    beta: 0.0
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
