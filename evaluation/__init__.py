"""Closed-loop evaluation of MAPF policies: instances, the episode loop, reference policies,
the POGEMA benchmark and its published results, statistics, plots and the Ray runner.

It sits between the data layers and the trainer (docs/architecture.md): it imports `mapf`,
`expert` and `tokenizer`, never `training` or `pipeline`. A trained checkpoint plays through
`training.ModelPolicy`, which implements this package's `EvalPolicy` protocol.

Modules: `suites` (benchmark folders -> instances; the packaged sets in `benchmark/` are the
default), `packed` (the package's compact suite file) and `pack_benchmark` (its converter from
a pogema-benchmark checkout), `baselines` (published results), `episode`
(the episode loop, the `EvalPolicy` protocol), `baseline_policies` (expert, greedy, random),
`shield` (CS-PIBT as a policy option), `variants` (`PolicySpec`: a picklable policy variant;
the expert's settings), `runner` (jobs, Ray workers), `cluster` (joining Ray), `held_out`
(generated held-out instances and the success rate on them), `summary` and `intervals` (means
with 95% intervals), `plots`; the `training evaluate` command: `settings` (its frozen
settings), `jobs` (the checked plan of episodes), `play` (playing it into OUT), `outputs` (the
files in OUT, resuming) and `cli` (parsing and printing).
"""
