// What the caller chooses: the mode, the budget, and the switches of lacam3's engineering
// (defaults are what the benchmark found best; bench/expert_bench.py measures each one).
#pragma once

#include <cstdint>

namespace expert {

enum class Mode { kPibt, kLacam, kLacamStar };

struct Options {
  Mode mode = Mode::kLacamStar;
  double time_limit_ms = 1000.0;
  int64_t max_iterations = -1;  // >= 0: deterministic budget, the clock is ignored
  uint64_t seed = 0;

  bool swap = true;                   // PIBT's swap technique
  int pibt_runs = 1;                  // Monte-Carlo configuration generation: PIBT runs per expansion
  bool scatter = true;                // space-utilisation guidance paths
  int scatter_margin = 10;            // guidance paths may be this much longer than shortest
  int scatter_rounds = 3;             // at most this many planning rounds
  double random_insert_init = 0.001;  // on a revisit, push the start node instead (probability)
  double random_insert_open = 0.01;   // after a solution, expand a random open node instead
  bool refiner = true;                // iterative refinement (LNS with SIPP) after a solution
  int refiner_group = 30;             // at most this many agents replanned together
  bool adaptive_neighbourhoods = true;  // MAPF-LNS's heuristics chosen adaptively, or random only
  double refine_share = 0.9;          // share of the work after the first solution spent refining
  bool soc_first = false;             // true: the refiner minimises (SoC, loss), not (loss, SoC)
};

}  // namespace expert
