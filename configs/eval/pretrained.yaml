# docs/RESULTS.md section 6: a policy on the in-distribution suites of issue 15's protocol:
# random and mazes at 8-64 agents on the first 64 maps each, decentralised, no shield, sampling
# (the field's default; --argmax beside it), the published baselines beside it in the summary:
# 768 episodes, 16 min with 2 workers on 2 quiet cores (the network compiled: --compile auto).
#   training evaluate --checkpoint pretrained --config configs/eval/pretrained.yaml --workers 2
#   training evaluate --checkpoint pretrained --config configs/eval/pretrained.yaml --workers 2 \
#       --suite warehouse --agents 32,64,96,128,160,192 --max-instances 32 --out outputs/eval/pretrained-warehouse
checkpoint: pretrained
suite: [random, mazes]
agents: [8, 16, 24, 32, 48, 64]
max_instances: 64
sample: true
reference: none
out: outputs/eval/pretrained
