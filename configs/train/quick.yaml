# A small LC-MAPF (the same architecture, 88 k parameters) that learns visibly within minutes on
# 2 CPU cores: training fit --config configs/train/quick.yaml --data data/default
# (tensorboard --logdir runs; see docs/benchmarks/train.md for its measured curve).
name: quick
seed: 0
run_dir: runs
model:
  width: 32
  heads: 2
  head_dim: 16
  encoder_layers: 1
  latent_tokens: 8
  latent_width: 32
  decoder_layers: 1
  rounds: 3  # decoder passes (the paper's R): two of them hear computed messages
optim:
  lr: 2.0e-3
  min_lr: 2.0e-4
  warmup_steps: 20
  betas: [0.9, 0.95]
  weight_decay: 0.1
data:
  path: data/default
  format: zarr
  batch_size: 4
  num_workers: 0
  shuffle_buffer: 2048
trainer:
  max_steps: 1000
  accumulate_grad_batches: 1
  precision: 32-true
  accelerator: cpu
  devices: 1
  log_every_n_steps: 5
  threads: 2
validation:
  every_n_steps: 25
  batches: 8
checkpoint:
  every_n_steps: 100
  last_every_n_steps: 100  # pipeline dagger's fits keep fewer periodic ones: a kill -9 loses <= 100 steps
closed_loop:
  every_n_steps: 0
