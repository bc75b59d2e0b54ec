# LC-MAPF as in the paper: the 3.24 M-parameter model, 800k optimizer steps of 32 samples x 16
# accumulation steps in bf16, AdamW (0.9, 0.95), weight decay 0.1 on matrices, lr 6e-4 -> 6e-5
# cosine after 8000 warm-up steps, gradient clipping 1.0.
# One GPU: training fit --config configs/train/lcmapf-3m.yaml --data data/lcmapf
# Eight GPUs: --set trainer.devices=8 --set trainer.strategy=ddp (the effective batch grows 8x;
# divide trainer.accumulate_grad_batches by 8 to keep the paper's 512 samples per step).
name: lcmapf-3m
seed: 0
run_dir: runs
model:
  width: 192
  heads: 3
  head_dim: 64
  encoder_layers: 3
  latent_tokens: 32
  latent_width: 96
  decoder_layers: 3
  rounds: 4  # the paper's R: 4 decoder passes, the first hearing only the learnt m0
  # The paper's text; the authors' code (MAPF-GPT-DDG deca40f) instead: head_norm: sequence,
  # empty_slot: learned, init: gpt2 (docs/training.md, the options table)
  head_norm: token
  empty_slot: masked
  init: fan_in
loss:
  every_round: false
  future_actions: [1]  # the authors' three heads on a_t, a_t+1, a_t+2: [4, 2, 1]
optim:
  lr: 6.0e-4
  min_lr: 6.0e-5
  warmup_steps: 8000
  decay_steps: 800000
  betas: [0.9, 0.95]
  weight_decay: 0.1
  decay: matrices  # the authors': all_2d (also their 2-D lambdas and m0)
data:
  path: data/lcmapf  # its neighbour rule (configs/generate/lcmapf.yaml: manhattan, the authors') goes into the checkpoint
  format: zarr
  batch_size: 32
  num_workers: 6
  shuffle_buffer: 16384
trainer:
  max_steps: 800000
  accumulate_grad_batches: 16
  precision: auto  # bf16-mixed on a GPU with bf16 (and on CPUs with AMX or AVX512-BF16), else 32-true
  accelerator: auto
  devices: 1
  strategy: auto
  num_nodes: 1
  gradient_clip_val: 1.0
  log_every_n_steps: 50
  compile: false
validation:
  every_n_steps: 2000
  batches: 100
checkpoint:
  every_n_steps: 5000
closed_loop:
  every_n_steps: 20000
  instances: 16
  map_type: random
  agents: 32
  seed: 900000
