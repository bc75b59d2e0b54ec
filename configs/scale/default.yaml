# LC-MAPF's large-scale experiment, the embedded CPU default (`training scale` with no flags
# plays exactly this): the shipped policy on one 256x256 random map per obstacle density, 1,000
# agents, a step cap of 32 (the whole run: a few minutes on 2 cores; docs/RESULTS.md section 7).
#   training scale --config configs/scale/default.yaml
# The paper's sizes: configs/scale/paper.yaml (a GPU).
checkpoint: pretrained
size: 256
densities: [0.0, 0.1, 0.2, 0.3]
agents: [1000]
maps: 1
max_steps: 32
sample: true
neighbours: checkpoint  # the tokenizer's neighbour rule the checkpoint was trained with
history: executed  # the moves made (the paper's text); intended: the actions chosen (the authors' wrapper)
device: cpu
threads: 1
progress_every: 8
out: outputs/large-scale
