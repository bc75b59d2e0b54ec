// Exact shortest-path distances from a cell to each of the 121 cells of its 11x11 window: the
// neighbour order. Distances are over the whole map (a wall can make a cell next door 50 steps
// away). On a map up to 64 columns wide one bit-parallel search of the map (mapf::BitGrid)
// gives them; on a wider one a search in the local patch settles them when it can prove them
// exact, otherwise a search over the map. Either stops once every window cell of the source's
// component is reached.
// The result is kept per source cell, so every later observation from a cell some agent stood
// on before (waiting, coming back, the next steps on a small map) is a lookup.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "breadth_first_search.hpp"
#include "mapf/bit_grid.hpp"
#include "local_patch.hpp"
#include "mapf/grid.hpp"
#include "mapf/moves.hpp"
#include "vocab.hpp"

namespace tokenizer {

class WindowDistances {
 public:
  static constexpr int32_t kUnreachable = std::numeric_limits<int32_t>::max();

  // `component`: connected-component label per cell (kept by reference, like `moves`).
  WindowDistances(const mapf::Grid& grid, const mapf::MoveTable& moves,
                  const std::vector<int32_t>& component)
      : grid_(grid), moves_(moves), component_(component), row_of_(grid.size(), -1), search_(grid) {
    if (mapf::BitGrid::fits(grid)) bits_.emplace(grid);
    mapf::Cell first_free = mapf::kNoCell;
    for (mapf::Cell c = 0; c < grid.size() && single_component_; ++c) {
      if (!grid.free(c)) continue;
      if (first_free == mapf::kNoCell) first_free = c;
      single_component_ = component[c] == component[first_free];
    }
  }

  // Distance from `source` to window cell window_index(drow, dcol), for all 121; kUnreachable
  // for obstacles, off-grid cells and other components. Valid until the next call.
  const int32_t* from(mapf::Cell source) {
    if (row_of_[source] < 0) build(source);
    return rows_.data() + static_cast<size_t>(row_of_[source]) * kWindowCells;
  }

  size_t bytes_allocated() const {
    return rows_.capacity() * sizeof(int32_t) + row_of_.size() * sizeof(int32_t);
  }

 private:
  void build(mapf::Cell source) {
    row_of_[source] = static_cast<int32_t>(rows_.size() / kWindowCells);
    rows_.resize(rows_.size() + kWindowCells, kUnreachable);
    int32_t* row = rows_.data() + rows_.size() - kWindowCells;
    row[kWindowCentre] = 0;
    if (bits_) return build_narrow(source, row);
    const int srow = grid_.row(source), scol = grid_.col(source);
    int targets = -1;  // window cells of the source's component, other than the source
    for (int r = srow - kWindowRadius; r <= srow + kWindowRadius; ++r)
      for (int c = scol - kWindowRadius; c <= scol + kWindowRadius; ++c)
        targets += grid_.inside(r, c) && component_[grid_.cell(r, c)] == component_[source];
    int farthest = 0;
    auto record = [&](const Reached& r) {
      if (!in_window(r.drow, r.dcol)) return false;
      row[window_index(r.drow, r.dcol)] = r.distance;
      farthest = std::max(farthest, r.distance);
      return true;
    };
    // The whole-map search reaches (and rewrites) every window cell the patch wrote.
    if (patch_.run(grid_, source, targets, record) > 0 || farthest > LocalPatch::kExactDistance)
      search_.run(moves_, source, targets, record);
  }

  // The bit-parallel search: its layers, restricted to the window cells of the source's
  // component not reached yet (`pending`, one mask per window row), until none is left.
  void build_narrow(mapf::Cell source, int32_t* row) {
    const int srow = grid_.row(source), scol = grid_.col(source);
    const uint64_t columns = mapf::BitGrid::columns(std::max(scol - kWindowRadius, 0),
                                                    std::min(scol + kWindowRadius, grid_.width() - 1));
    std::array<uint64_t, kWindowSide> pending;
    int left = 0;  // window rows with a cell pending (counting rows needs no popcount)
    for (int w = 0; w < kWindowSide; ++w) {
      const int r = srow - kWindowRadius + w;
      pending[w] = bits_->free_row(r) & columns;
      if (r == srow) pending[w] &= ~(uint64_t{1} << scol);
      if (!single_component_)
        for (uint64_t bits = pending[w]; bits != 0; bits &= bits - 1) {
          const int c = __builtin_ctzll(bits);
          if (component_[grid_.cell(r, c)] != component_[source]) pending[w] &= ~(uint64_t{1} << c);
        }
      left += pending[w] != 0;
    }
    if (left == 0) return;
    bits_->search(source, [&](int distance, int first, int last, const uint64_t* reached) {
      for (int r = std::max(first, srow - kWindowRadius); r <= std::min(last, srow + kWindowRadius); ++r) {
        const int w = r - srow + kWindowRadius;
        uint64_t hit = reached[r] & pending[w];
        if (hit == 0) continue;
        pending[w] &= ~hit;
        left -= pending[w] == 0;
        for (; hit != 0; hit &= hit - 1)
          row[w * kWindowSide + __builtin_ctzll(hit) - scol + kWindowRadius] = distance;
      }
      return left > 0;
    });
  }

  const mapf::Grid& grid_;
  const mapf::MoveTable& moves_;
  const std::vector<int32_t>& component_;
  std::vector<int32_t> row_of_;  // per source cell: its row in rows_, or -1 before its search
  std::vector<int32_t> rows_;    // kWindowCells distances per row
  LocalPatch patch_;
  BreadthFirstSearch search_;
  std::optional<mapf::BitGrid> bits_;  // maps up to mapf::BitGrid::kMaxWidth columns
  bool single_component_ = true;       // all free cells in one component (no per-cell check)
};

}  // namespace tokenizer
