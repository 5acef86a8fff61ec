# The largest run that trains a useful task-conditioned subgoal model on 2 CPU cores in
# about an hour.
#
# Why these choices (the speeds they rest on: docs/design.md, "The subgoal model", and
# docs/subgoal_model.md, "What the presets rest on"):
# - Network: the paper's, unchanged (1.8 M parameters, attention at the lowest level).
#   Shrinking it saves less than shrinking the image and costs quality.
# - 64 px, not 120: a training sample costs about a quarter as much, so an hour holds
#   several times the samples; at 120 px the same hour leaves a DDPM blurry.
#   64 = 4 x 16: attention runs at 16x16. The predictor's image_size is then 64:
#   the env renders to 64 px, with the data's render preset (lite, the default).
# - bf16-mixed: faster than fp32 on a CPU with bfloat16 units; the loss is computed in
#   fp32.
# - batch 16, lr 2e-4: a CPU runs a batch of 16 faster per sample than one of 8 and far
#   faster than the paper's 2; with 8x fewer optimizer steps than batch 2, a 2x higher
#   learning rate recovers most of the progress per sample. EMA 0.999 spans ~1000 of
#   those steps.
# - A fixed budget of optimizer steps (max_steps 3,000 ≈ 5 epochs of the ≈9,400
#   training pairs of dreamer/kitchen-expert-v1), so two runs compare at the same
#   budget whatever else the machine is doing; max_time 1 h 45 is only a safety stop.
#   To train longer, resume with --ckpt_path last and a larger --trainer.max_steps
#   (and --trainer.max_time null, or a larger one: a resumed run's clock starts at the
#   training time its checkpoint has already spent).
# - Task-conditioned: the task in progress at I_t enters as a class embedding, dropped
#   to the null task for 10 % of the pairs (classifier-free guidance), so the same
#   weights also dream without a task. The unconditioned run of the same budget, to
#   compare with: add --config configs/diffusion/cpu_unconditioned.yaml (a variant of
#   this preset holds only what differs: see its header).
# - On a machine whose cores are busy with other work, run with OMP_NUM_THREADS=1:
#   two threads contending with other processes are several times slower than one
#   (docs/subgoal_model.md, "What the presets rest on").
seed_everything: 0
trainer:
  accelerator: cpu
  devices: 1
  precision: bf16-mixed
  max_epochs: 1000
  max_steps: 3000
  max_time: "00:01:45:00"
  gradient_clip_val: 1.0
  check_val_every_n_epoch: 1
  log_every_n_steps: 10
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/diffusion
      name: cpu
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: &checkpoints runs/diffusion/cpu/checkpoints
        filename: "epoch={epoch}-step={step}-psnr={val/psnr:.2f}"
        auto_insert_metric_name: false
        monitor: val/psnr
        mode: max
        save_top_k: 1
    # Lightning 2.6 refreshes the best callback's last.ckpt only when a new best is
    # saved; this one rewrites last.ckpt every epoch, so --ckpt_path last resumes from
    # the latest epoch.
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
      sample_size: 64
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
      # The expert's tasks (src.kitchen.expert.SOLVABLE_TASKS); class 5 is the null task.
      task_vocabulary: [kettle, microwave, light switch, slide cabinet, bottom burner]
  num_train_timesteps: 1000
  beta_start: 1.0e-4
  beta_end: 0.02
  beta_schedule: linear
  optimizer:
    class_path: torch.optim.AdamW
    init_args:
      lr: 2.0e-4
  ema_decay: 0.999
  # Diffuse the change from I_t, not I_{t+k} itself: at CPU budgets a frame-target
  # DDPM still paints the static kitchen badly, below copying the current frame, while
  # a residual model starts from "nothing moves" and spends its capacity on the pixels
  # that move (the scores: docs/subgoal_model.md, "Two departures from the paper").
  prediction_target: residual
  # Predict x0 (the residual) rather than ε: static pixels are then an output of 0, not
  # an exact 1/σ_t rescaling of the input; the shipped model samples clean frames, where
  # the residual model with ε was still speckled after 6 epochs (docs/subgoal_model.md,
  # the same paragraph; the shipped model's run: checkpoints/README.md).
  prediction_type: sample
  condition_dropout: 0.1
  eval_sampler: ddim
  eval_steps: 5
  # Spread over every validation episode (a stride through the split), not the first pairs.
  eval_samples: 96
  image_every_n_epochs: 1
  image_samples: 8
data:
  class_path: src.data.FramePairDataModule
  init_args:
    dataset_id: dreamer/kitchen-expert-v1
    k: 5
    # All 60 expert episodes (≈11,700 pairs at k = 5), split by episode 48 / 6 / 6 into
    # train / val / test; the expert's episodes are shorter than D4RL's human ones.
    num_episodes: null
    val_fraction: 0.1
    test_fraction: 0.1
    image_size: 64
    batch_size: 16
    num_workers: 0
