# Candidate "unet_pooled": the shipped subgoal UNet's own conv-in, down path and mid
# block, frozen, averaged over the image (the paper's shared embedding: the features the
# dream itself is computed from). Nothing is trained, so nothing is fitted: export it
# straight from this preset,
#   python -m src.cli export_encoder --config configs/encoder/unet_pooled.yaml
# (fit refuses it with that command; add --overwrite to replace the shipped
# checkpoints/encoder_unet_pooled.safetensors, or give --out another path).
#
# Why these choices:
# - subgoal_model: subgoal_cpu, the env's default model when this encoder was exported
#   and measured (2026-12-23; a bare name is the shipped file, as in the env's
#   checkpoint), the one whose dreams the env then measured distance to. The env's default
#   is subgoal_patch2_distill since 2026-12-24.
# - The UNet sees the frame as the current one, zeros as the noisy future and the last
#   diffusion time (unet_timestep null): the input of its one-step DDIM dream with the
#   noise at its mean, and the null task, so z does not depend on a task.
# - latent_dim 64: the mid block is 96 wide; a fixed seeded projection with orthonormal
#   rows maps it to d = 64, the size of the other candidates. --model.latent_dim 96
#   keeps the pooled features as they are.
# - The data section names the frames and split the bench scores; the export records
#   the subgoal model's own training data, which is the same.
model:
  class_path: src.encoder.module.FrameEncoder
  init_args:
    objective: unet_pooled
    image_size: 64
    latent_dim: 64
    subgoal_model: subgoal_cpu.safetensors
    unet_timestep: null
    projection_seed: 0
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
