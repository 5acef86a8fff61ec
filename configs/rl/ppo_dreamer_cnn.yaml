# What the paper did not try: ppo_dreamer with SB3's CNN on the frames instead of the
# flattened MLP input; only the policy's input network differs.
#
# MultiInputPolicy on the Dict observation: NatureCNN on the current frame (achieved_goal)
# and on the imagined subgoal (desired_goal), an MLP on the 59-dim state, then the
# paper's pi/vf heads. NatureCNN needs frames of at least 36 px: the default model's
# 64 px is fine; a 32 px test model is not. VecNormalize normalises the state only;
# frames stay uint8 and SB3 scales them to [0, 1].
base: ppo_dreamer.yaml
variant: ppo_dreamer_cnn
env:
  observation: dict
  # A Dict observation holds every key: ppo_dreamer's choice of flat keys does not apply.
  observation_keys: null
policy:
  name: MultiInputPolicy
  features_extractor: default  # SB3's: NatureCNN on each frame
