// The tokens of a schema v2 shard's samples straight from its plan arrays (storage/plans.py):
// maps packed to bits, every agent's start and goal, the moves it made, an instance's slice of
// each given by a pointer array. One context per run of consecutive samples of one instance,
// as storage.plans.tokenize makes them one Python call per instance, so the tokens are the
// same byte for byte; here without Python between the instances of a shard.
#pragma once

#include <cstddef>
#include <cstdint>

#include "context.hpp"

namespace tokenizer {

// Borrowed views of storage.plans.PLAN_ARRAYS; each array's length is given, so a damaged
// shard raises instead of reading out of bounds.
struct PlanArrays {
  const int16_t* map_shape;  // [instances, 2]: height, width
  const uint8_t* map_bits;   // obstacles, numpy.packbits of the row-major cells (first cell = high bit)
  const int64_t* map_ptr;    // [instances + 1]: each map's bytes in map_bits
  const int16_t* starts;     // [agents, 2]
  const int16_t* goals;      // [agents, 2]
  const int64_t* agent_ptr;  // [instances + 1]: each instance's agents in starts and goals
  const uint8_t* moves;      // per instance T x N action ids (0..4)
  const int64_t* moves_ptr;  // [instances + 1]
  size_t instances, map_bytes, agents, move_count;
};

// Agent rows of the samples (sample_instance[i], sample_t[i]), i < count: what
// tokenize_samples writes. Throws std::invalid_argument for a sample outside the shard.
size_t sample_rows(const PlanArrays& plans, const int64_t* sample_instance, const int64_t* sample_t,
                   size_t count);

// Writes rows x 256 tokens and rows x 13 adjacency, the samples' rows back to back in sample
// order, every context with neighbour rule `rule`. Throws std::invalid_argument naming the
// instance for inconsistent arrays, a move that is no action, or a position off the map's free cells.
void tokenize_samples(const PlanArrays& plans, const int64_t* sample_instance, const int64_t* sample_t,
                      size_t count, uint8_t* tokens, int16_t* adjacency, NeighbourRule rule);

}  // namespace tokenizer
