// The free cells of a map at most 64 columns wide as one 64-bit word per row, and a
// breadth-first search over them that advances a whole row of its frontier with a few shifts
// and masks. A queue-based search pays about one mispredicted branch per neighbour it checks,
// which is most of its time on the small maps of training data; this one has no data-dependent
// branch per cell. It yields the search layer by layer (the cells first reached at each
// distance, as row masks), so callers read exact distances without paths.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "mapf/grid.hpp"

namespace mapf {

class BitGrid {
 public:
  static constexpr int kMaxWidth = 64;
  static bool fits(const Grid& grid) { return grid.width() <= kMaxWidth; }

  // `grid` must fit. Rows are stored with an empty row either side (index row + 1).
  explicit BitGrid(const Grid& grid)
      : width_(grid.width()), free_(grid.height() + 2, 0), seen_(free_.size()), front_(free_.size()),
        next_(free_.size()) {
    for (int row = 0; row < grid.height(); ++row)
      for (int col = 0; col < width_; ++col)
        if (grid.free(row, col)) free_[row + 1] |= uint64_t{1} << col;
  }

  // The bits of columns first..last (0 <= first <= last < kMaxWidth).
  static uint64_t columns(int first, int last) { return (~uint64_t{0} >> (63 - last)) & (~uint64_t{0} << first); }

  int height() const { return static_cast<int>(free_.size()) - 2; }
  // Bit c: cell (row, c) is free; 0 for rows off the map.
  uint64_t free_row(int row) const { return row < 0 || row >= height() ? 0 : free_[row + 1]; }

  // Searches from the free cell `source`, calling `layer(distance, first, last, reached)` for
  // distance 1, 2, ...: reached[row] (rows first..last) holds the cells first reached at that
  // distance. Stops when `layer` returns false or no cell is left to reach. Not reentrant.
  template <class Layer>
  void search(Cell source, Layer&& layer) {
    std::fill(seen_.begin(), seen_.end(), 0);
    std::fill(front_.begin(), front_.end(), 0);
    const int start = source / width_ + 1;
    seen_[start] = front_[start] = uint64_t{1} << (source % width_);
    int low = start, high = start;  // padded rows holding the frontier
    const int last_row = height();
    for (int distance = 1;; ++distance) {
      const int from = std::max(low - 1, 1), to = std::min(high + 1, last_row);
      low = last_row + 1;
      high = 0;
      for (int r = from; r <= to; ++r) {
        const uint64_t f = front_[r];
        next_[r] = (f | f << 1 | f >> 1 | front_[r - 1] | front_[r + 1]) & free_[r] & ~seen_[r];
        if (next_[r] != 0) {
          low = std::min(low, r);
          high = r;
        }
      }
      if (high == 0) return;
      for (int r = from; r <= to; ++r) {
        seen_[r] |= next_[r];
        front_[r] = next_[r];
      }
      if (!layer(distance, low - 1, high - 1, next_.data() + 1)) return;
    }
  }

 private:
  int width_;
  std::vector<uint64_t> free_;
  std::vector<uint64_t> seen_, front_, next_;  // search buffers, one word per padded row
};

}  // namespace mapf
