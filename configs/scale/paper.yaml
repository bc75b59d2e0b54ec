# LC-MAPF's large-scale experiment at the paper's sizes: 256x256 random maps with 0/10/20/30%
# obstacles, 1,000 to 5,000 agents, episodes up to 2,048 steps (a makespan of 2,048 = unsolved);
# the paper reports 0.12 s per step at 1,000 agents and 0.65 s at 5,000 on one GPU.
#   training scale --config configs/scale/paper.yaml --checkpoint CKPT
# An interrupted run resumes per episode (the same command again).
checkpoint: pretrained
size: 256
densities: [0.0, 0.1, 0.2, 0.3]
agents: [1000, 2000, 3000, 4000, 5000]
maps: 1
max_steps: 2048
sample: true
neighbours: checkpoint  # the tokenizer's neighbour rule the checkpoint was trained with
history: executed  # the moves made (the paper's text); intended: the actions chosen (the authors' wrapper)
device: cuda
progress_every: 128
out: outputs/large-scale-paper
