// The tokenizer of one instance (a map and its agents' goals): every agent's 256 tokens and
// its communication adjacency at a timestep, all agents at once (docs/design.md 5).
//
// The per-map and per-goal data (move table, components, goal distances, the window
// distances of the cells agents have stood on) live as long as the context; positions and
// history change every call. One context is not safe to use from two
// threads at once (it reuses its search buffers).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "breadth_first_search.hpp"
#include "goal_tables.hpp"
#include "local_patch.hpp"
#include "mapf/bit_grid.hpp"
#include "mapf/distance_table.hpp"
#include "mapf/grid.hpp"
#include "mapf/moves.hpp"
#include "vocab.hpp"
#include "window_distances.hpp"

namespace tokenizer {

enum class GoalStore { kDense, kCompact };

// Who fills an observer's 13 slots (docs/design.md 5): the agents inside its 11x11 window,
// nearest first, ties by agent index, the observer itself first. kPath: nearest by shortest
// path over the map, agents it cannot reach left out (MAPF-GPT's training generator).
// kManhattan: nearest by |drow| + |dcol|, reachable or not (the LC-MAPF authors' generator).
enum class NeighbourRule { kPath, kManhattan };

// The store goal_tables="auto" picks without a shared table: dense (int32 tables, fastest)
// while they take at most 64 MiB, else compact.
inline GoalStore automatic_store(size_t agents, size_t cells) {
  constexpr size_t kDenseBudgetBytes = size_t{64} << 20;
  return agents * cells * sizeof(mapf::Dist) <= kDenseBudgetBytes ? GoalStore::kDense : GoalStore::kCompact;
}

class Context {
 public:
  // `shared` (optional) is a distance table for the same grid and goals, e.g. the expert's;
  // it must outlive the context and implies the dense store.
  Context(std::shared_ptr<const mapf::Grid> grid, std::vector<mapf::Cell> goals,
          mapf::DistanceTable* shared, GoalStore store, NeighbourRule rule = NeighbourRule::kPath);

  Context(const Context&) = delete;  // the goal tables point into it
  Context& operator=(const Context&) = delete;

  int num_agents() const { return static_cast<int>(goals_.size()); }
  GoalStore store() const { return dense_ ? GoalStore::kDense : GoalStore::kCompact; }
  NeighbourRule neighbour_rule() const { return rule_; }
  size_t goal_table_bytes() const;
  size_t window_distance_bytes() const { return window_distances_.bytes_allocated(); }

  // One timestep. `positions`: N (row, col) pairs; `history`: N x 5 action ids, oldest
  // first, -1 = no move yet. Writes `tokens` (N x 256) and `adjacency` (N x 13).
  // Throws std::invalid_argument for bad positions or history, naming the agent.
  void tokenize(const int64_t* positions, const int8_t* history, uint8_t* tokens,
                int16_t* adjacency);

  // Every step of a plan `paths` ((steps + 1) x N (row, col) pairs): history from the moves
  // made, action ids of the moves to the next step. Writes steps x N x {256, 13, 1}.
  void tokenize_trajectory(const int64_t* paths, int steps, uint8_t* tokens,
                           int16_t* adjacency, uint8_t* actions);

  // What tokenize_trajectory writes at `count` of the plan's `total` steps (`steps`: any order,
  // repeats allowed), each from its own positions and the five moves before it, without the
  // steps in between (their window searches). Writes count x N x {256, 13, 1}.
  void tokenize_steps(const int64_t* paths, int total, const int64_t* steps, int count,
                      uint8_t* tokens, int16_t* adjacency, uint8_t* actions);

 private:
  // One timestep; `what` names the positions in error messages ("positions", "paths[4]").
  void step(const int64_t* positions, const int8_t* history, uint8_t* tokens,
            int16_t* adjacency, const std::string& what);
  // Reads and checks one position per agent and marks them on the occupancy map.
  void place_agents(const int64_t* positions, const std::string& what);
  // Unmarks the first `count` agents' positions.
  void clear_agents(int count);
  bool closer(int agent, mapf::Cell from, mapf::Cell to);
  // Per-agent parts of a slot that do not depend on who observes: 5 history tokens, greedy.
  void prepare_slot_tails(const int8_t* history);

  // The 121 window tokens, from either goal store; `apart`: distances from the agent's cell
  // to its window cells (WindowDistances).
  void window_dense(int agent, uint8_t* tokens);
  void window_compact(int agent, const int32_t* apart, uint8_t* tokens);
  // Potentials of the far_ window cells from their known window neighbours; false if some
  // cannot be reached that way.
  bool fill_from_window(int agent, uint8_t* tokens);
  // Collects the window's agents the rule admits into neighbours_ (see there); `apart` is
  // only read by the path rule.
  void find_neighbours(int agent, const int32_t* apart);
  // Fills the 13 slots and the adjacency row from neighbours_ (sorted here).
  void write_slots(int agent, uint8_t* tokens, int16_t* adjacency);

  std::shared_ptr<const mapf::Grid> grid_;
  std::vector<mapf::Cell> goals_;
  NeighbourRule rule_;
  mapf::MoveTable moves_;
  std::vector<int32_t> component_;
  WindowDistances window_distances_;
  std::optional<DenseGoalTables> dense_;
  std::optional<CompactGoalTables> compact_;
  LocalPatch patch_;
  BreadthFirstSearch search_;

  // Per call.
  std::vector<mapf::Cell> positions_;
  std::vector<std::array<int32_t, 2>> position_points_;  // (row, col) of positions_: no division
  std::vector<int32_t> order_;      // agents in the order they are observed
  std::vector<int32_t> occupant_;   // per cell: the agent standing there, or -1
  std::vector<uint64_t> occupied_;  // maps up to 64 columns: per row, a bit per occupied cell
  std::vector<int32_t> potential_;  // compact store: d(cell, goal) - d(position, goal)
  std::array<int32_t, kWindowCells> window_potential_;  // the same, of one window
  std::vector<int> far_;  // window cells too far from the centre to read directly
  std::vector<std::array<uint8_t, kSlotTokens - 4>> slot_tails_;
  std::vector<std::array<int32_t, 2>> goal_points_;  // (row, col) of goals_
  // One observer's neighbours as distance << 32 | agent (the rule's distance): sorted, by
  // distance then agent index.
  std::vector<uint64_t> neighbours_;
};

}  // namespace tokenizer
