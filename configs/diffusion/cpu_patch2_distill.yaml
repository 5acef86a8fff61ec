# cpu_patch2 fine-tuned to dream toward each task as the shipped cpu model does: the
# cheap student (a quarter of the cpu model's FLOPs a dream) dreams sharper frames than
# the cpu model but toward the task in progress less often (the task directions on the
# test split: results/dream_cost/README.md), and more steps of its own training did not
# change that. The data show each frame's future only for the task in progress; here every pair
# is also dreamed toward another task, drawn at random from the vocabulary, and
# regressed onto the shipped cpu model's dream for it (SubgoalDDPM's teacher), so the
# student learns how the dream should change with the task.
#   python -m src.cli fit --config configs/diffusion/cpu.yaml \
#       --config configs/diffusion/cpu_patch2.yaml \
#       --config configs/diffusion/cpu_patch2_distill.yaml \
#       --ckpt_path "runs/diffusion/cpu_patch2/checkpoints/epoch=9-step=6190-psnr=29.21.ckpt"
# Only what differs from cpu_patch2.yaml:
# - the teacher, at weight 1: the data loss and the distillation loss are both MSEs of
#   the same residual frames;
# - from the 6,190-step cpu_patch2 checkpoint, 1,238 more optimizer steps (2 epochs):
#   to step 7,428. The model scored is the last checkpoint, fixed in
#   advance, not the one of the best val PSNR (which cannot see the task direction);
# - no time limit: cpu.yaml's max_time counts the training time the resumed checkpoint
#   has already spent, so it would stop this run after 1 h 45 of cpu_patch2's training
#   and its own together;
# - its own run directory.
trainer:
  max_steps: 7428
  max_time: null
  logger:
    class_path: lightning.pytorch.loggers.TensorBoardLogger
    init_args:
      save_dir: runs/diffusion
      name: cpu_patch2_distill
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: runs/diffusion/cpu_patch2_distill/checkpoints
        filename: last
        monitor: null
        save_top_k: 1
        save_on_train_epoch_end: true
        enable_version_counter: false
model:
  teacher: checkpoints/subgoal_cpu.safetensors
  distill_weight: 1.0
