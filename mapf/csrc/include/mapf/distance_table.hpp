// Exact shortest-path distances to each agent's goal, computed lazily.
//
// One table per agent; a table is a breadth-first search from the goal that is expanded only
// as far as the queries so far required (lacam3's lazy distance table), so agents whose
// distances are never asked for cost nothing, and those asked only near their goal cost
// little. The expert and the tokenizer share one DistanceTable per instance.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <vector>

#include "mapf/bit_grid.hpp"
#include "mapf/grid.hpp"
#include "mapf/moves.hpp"

namespace mapf {

using Dist = int32_t;
constexpr Dist kUnreachable = INT32_MAX;

class DistanceTable {
 public:
  DistanceTable(std::shared_ptr<const Grid> grid, std::vector<Cell> goals)
      : grid_(std::move(grid)), moves_(*grid_), goals_(std::move(goals)), searches_(goals_.size()) {
    for (Cell g : goals_)
      if (!grid_->free(g)) throw std::invalid_argument("goal on an obstacle or off the grid");
    if (BitGrid::fits(*grid_)) bits_.emplace(*grid_);
  }

  const Grid& grid() const { return *grid_; }
  const std::shared_ptr<const Grid>& grid_ptr() const { return grid_; }
  int num_agents() const { return static_cast<int>(goals_.size()); }
  Cell goal(int agent) const { return goals_[agent]; }

  // Shortest-path length from `c` to agent's goal; kUnreachable for obstacles, off-grid cells
  // and cells in another connected component.
  Dist get(int agent, Cell c) {
    if (!grid_->free(c)) return kUnreachable;
    Search& s = searches_[agent];
    if (s.dist.empty()) start(s, goals_[agent]);
    while (s.dist[c] == kUnreachable && !s.frontier.empty()) expand(s);
    return s.dist[c];
  }

  // The whole table of one agent (expands its search to completion; on a narrow map not
  // searched yet, in one bit-parallel search: the same distances, 3-4x faster measured).
  const std::vector<Dist>& full(int agent) {
    Search& s = searches_[agent];
    if (s.dist.empty() && bits_) {
      s.dist.assign(grid_->size(), kUnreachable);
      s.dist[goals_[agent]] = 0;
      const int width = grid_->width();
      bits_->search(goals_[agent], [&](int distance, int first, int last, const uint64_t* reached) {
        for (int row = first; row <= last; ++row)
          for (uint64_t bits = reached[row]; bits != 0; bits &= bits - 1)
            s.dist[row * width + __builtin_ctzll(bits)] = distance;
        return true;
      });
      return s.dist;
    }
    if (s.dist.empty()) start(s, goals_[agent]);
    while (!s.frontier.empty()) expand(s);
    return s.dist;
  }

  // Number of agents whose table has been allocated (for memory reports).
  int tables_allocated() const {
    int n = 0;
    for (const Search& s : searches_) n += !s.dist.empty();
    return n;
  }
  size_t bytes_allocated() const {
    return static_cast<size_t>(tables_allocated()) * grid_->size() * sizeof(Dist);
  }

 private:
  struct Search {
    std::vector<Dist> dist;  // kUnreachable = not reached yet (or never, once frontier is empty)
    std::deque<Cell> frontier;
  };

  void start(Search& s, Cell goal) {
    s.dist.assign(grid_->size(), kUnreachable);
    s.dist[goal] = 0;
    s.frontier.push_back(goal);
  }

  void expand(Search& s) {
    Cell c = s.frontier.front();
    s.frontier.pop_front();
    for (Cell n : moves_.neighbours(c)) {
      if (s.dist[n] == kUnreachable) {
        s.dist[n] = s.dist[c] + 1;
        s.frontier.push_back(n);
      }
    }
  }

  std::shared_ptr<const Grid> grid_;
  MoveTable moves_;
  std::vector<Cell> goals_;
  std::vector<Search> searches_;
  std::optional<BitGrid> bits_;  // maps up to BitGrid::kMaxWidth columns
};

}  // namespace mapf
