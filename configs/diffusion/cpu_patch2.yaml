# The cpu preset at a quarter of the compute per dream: the same UNet, trained the same
# way on the same frames, but folding each 2×2 patch of pixels into channels first
# (space-to-depth), so every layer runs at 32, 16 and 8 px instead of 64, 32 and 16, and
# with attention only in the mid block (8×8). One batch-1 forward: 0.596 GFLOP against
# the cpu preset's 2.420 (torch.utils.flop_counter; `python -m src.cli bench subgoal_nets`).
#   python -m src.cli fit --config configs/diffusion/cpu.yaml \
#       --config configs/diffusion/cpu_patch2.yaml
# Only what differs from cpu.yaml:
# - the network's patch_size and block types;
# - one step: trained only at t = T − 1, the one time DDIM-1 (the env's sampler) calls the
#   network, and validated with DDIM-1; multi-step samplers are not trained. After
#   epoch 1 it scored 23.89 dB val PSNR, the same network with the cpu preset's uniform
#   times 23.65 (DDIM-5), both below the cpu model's 24.79 at that point.
# - 3,714 optimizer steps at batch 16 (6 epochs): twice the cpu model's 1,857, at a
#   quarter of the FLOPs a sample, so half its training compute. Val PSNR after each
#   epoch: 23.89, 24.44, 25.78, 26.76, 27.50, 28.03 dB (the cpu model: 26.90 after 3).
# - float32: it was trained on an AMD EPYC with AVX2 only, where torch emulates bfloat16;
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
