# The whole POGEMA benchmark with each suite's own agent counts (as the published results).
#   training evaluate --checkpoint CKPT --config configs/eval/pogema.yaml --workers 2
suite: [random, mazes, warehouse, movingai, puzzles]
expert:
  time_limit: 1.0
out: outputs/eval/pogema
# The observation: the tokenizer's neighbour rule the checkpoint was trained on (manhattan, the
# authors', for a network trained on configs/generate/lcmapf.yaml data), and the moves made in
# the history (the paper's text; `intended` is the authors' wrapper: the actions chosen).
neighbours: checkpoint
history: executed
