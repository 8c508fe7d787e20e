# tools/bench_update.py: the PPO update of train.py at its observation shapes, under variants of the
# training config (each a list of overrides), timed on the same card in one run.
defaults:
  - train
  - _self_

bench_update:
  policy_meta: checkpoints/b1z1/gamma/policy_meta.json  # observation shapes and action count of a run
  warmup: 1             # untimed updates (cuDNN autotune, allocator)
  iterations: 3         # timed updates per variant
  variants:             # name: overrides of this config; every variant starts from the same weights
    fp32: [train.tf32=false, train.compile_encoders=false]
    tf32: [train.tf32=true, train.compile_encoders=false]
    bf16: [train.tf32=true, train.compile_encoders=false, train.runner.algorithm.use_mixed_precision=true]
    tf32_cudnn_benchmark: [train.tf32=true, train.compile_encoders=false, train.cudnn_benchmark=true]
    critic_state_only: [train.tf32=true, train.compile_encoders=false, 'train.runner.obs_groups.critic=[state]']   # the critic's encoders' share of the update
    critic_no_depth: [train.tf32=true, 'train.runner.obs_groups.critic=[state,grasp]']   # compiled; the critic's CNN's share
    compiled: [train.tf32=true, train.compile_encoders=true]   # torch.compile on the PointNet and CNN encoders
    # the image encoders' layout and the first convolution's zero-padded channels (speed only), compiled:
    cnn_nhwc: [train.tf32=true, train.runner.actor.cnn_channels_last=true, train.runner.critic.cnn_channels_last=true]
    cnn_pad4: [train.tf32=true, train.runner.actor.cnn_input_channel_multiple=4, train.runner.critic.cnn_input_channel_multiple=4]
    cnn_nhwc_pad4: [train.tf32=true, train.runner.actor.cnn_channels_last=true, train.runner.critic.cnn_channels_last=true,
                    train.runner.actor.cnn_input_channel_multiple=4, train.runner.critic.cnn_input_channel_multiple=4]
    cnn_nhwc_pad8: [train.tf32=true, train.runner.actor.cnn_channels_last=true, train.runner.critic.cnn_channels_last=true,
                    train.runner.actor.cnn_input_channel_multiple=8, train.runner.critic.cnn_input_channel_multiple=8]
  only: null            # names of the variants to time (null = all)
  count_flops: true     # one eager update's matmul and convolution FLOPs per variant, and the TFLOP/s reached
  profile: false        # true: also one profiled update per variant (DIR/profile_<variant>.txt)
  out: null
