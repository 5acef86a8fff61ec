# The cpu preset at a quarter of the compute per dream: the same UNet, trained the same
# way on the same frames, but folding each 2×2 patch of pixels into channels first
# (space-to-depth), so every layer runs at 32, 16 and 8 px instead of 64, 32 and 16, and
# with attention only in the mid block (8×8). One batch-1 forward costs about a quarter
# of the cpu preset's FLOPs (the counts and times, `python -m src.cli bench
# subgoal_nets`: docs/performance.md, "The cost of a dream").
#   python -m src.cli fit --config configs/diffusion/cpu.yaml \
#       --config configs/diffusion/cpu_patch2.yaml
# Only what differs from cpu.yaml:
# - the network's patch_size and block types;
# - one step: trained only at t = T − 1, the one time DDIM-1 (the env's sampler) calls the
#   network, and validated with DDIM-1; multi-step samplers are not trained. It scored
#   no worse than the same network at the cpu preset's uniform times (after epoch 1:
#   docs/subgoal_model.md, "What the presets rest on").
# - 3,714 optimizer steps at batch 16 (6 epochs): twice the cpu model's 1,857, at a
#   quarter of the FLOPs a sample, so half its training compute (its val PSNR epoch by
#   epoch: checkpoints/README.md).
# - float32: torch only emulates bfloat16, far slower, on a CPU without bfloat16 units,
#   such as the one it was trained on (checkpoints/README.md);
# - its own run directory.
trainer:
  precision: 32-true
  max_steps: 3714
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/diffusion
      name: cpu_patch2
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/diffusion/cpu_patch2/checkpoints
        filename: "epoch={epoch}-step={step}-psnr={val/psnr:.2f}"
        auto_insert_metric_name: false
        monitor: val/psnr
        mode: max
        save_top_k: 1
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/diffusion/cpu_patch2/checkpoints
        filename: last
        monitor: null
        save_top_k: 1
        save_on_train_epoch_end: true
        enable_version_counter: false
model:
  train_timesteps: [999, 1000]
  eval_steps: 1
  net:
    init_args:
      patch_size: 2
      down_block_types: [DownBlock2D, DownBlock2D, DownBlock2D]
      up_block_types: [UpBlock2D, UpBlock2D, UpBlock2D]
