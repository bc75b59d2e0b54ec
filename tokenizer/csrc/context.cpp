#include "context.hpp"

#include <algorithm>
#include <cstdlib>
#include <numeric>
#include <stdexcept>

#include "mapf/components.hpp"

namespace tokenizer {

using mapf::Cell;
using mapf::Dist;

using mapf::point_text;

Context::Context(std::shared_ptr<const mapf::Grid> grid, std::vector<Cell> goals,
                 mapf::DistanceTable* shared, GoalStore store, NeighbourRule rule)
    : grid_(std::move(grid)),
      goals_(std::move(goals)),
      rule_(rule),
      moves_(*grid_),
      component_(mapf::connected_components(moves_)),
      window_distances_(*grid_, moves_, component_),
      search_(*grid_),
      occupant_(grid_->size(), -1) {
  if (mapf::BitGrid::fits(*grid_)) occupied_.assign(grid_->height(), 0);
  if (goals_.size() > static_cast<size_t>(INT16_MAX))
    throw std::invalid_argument("at most 32767 agents (adjacency holds int16 indices), got " +
                                std::to_string(goals_.size()));
  for (size_t a = 0; a < goals_.size(); ++a) {
    if (!grid_->free(goals_[a]))
      throw std::invalid_argument("goals[" + std::to_string(a) + "] is an obstacle or off the grid");
    goal_points_.push_back({grid_->row(goals_[a]), grid_->col(goals_[a])});
  }
  if (shared != nullptr) {
    if (store != GoalStore::kDense)
      throw std::invalid_argument("a shared DistanceTable needs goal_tables='dense' (or 'auto')");
    const mapf::Grid& g = shared->grid();
    bool same_grid = g.height() == grid_->height() && g.width() == grid_->width() &&
                     g.blocked() == grid_->blocked();
    bool same_goals = shared->num_agents() == num_agents();
    for (int a = 0; same_goals && a < num_agents(); ++a) same_goals = shared->goal(a) == goals_[a];
    if (!same_grid || !same_goals)
      throw std::invalid_argument("the shared DistanceTable was built for another grid or goals");
    dense_.emplace(*shared, nullptr);
  } else if (store == GoalStore::kDense) {
    auto owned = std::make_unique<mapf::DistanceTable>(grid_, goals_);
    mapf::DistanceTable& table = *owned;
    dense_.emplace(table, std::move(owned));
  } else {
    compact_.emplace(*grid_, moves_, goals_);
    potential_.assign(grid_->size(), 0);
  }
}

size_t Context::goal_table_bytes() const {
  return dense_ ? dense_->bytes_allocated() : compact_->bytes_allocated();
}

void Context::place_agents(const int64_t* positions, const std::string& what) {
  positions_.resize(goals_.size());
  position_points_.resize(goals_.size());
  for (int a = 0; a < num_agents(); ++a) {
    const int64_t row = positions[2 * a], col = positions[2 * a + 1];
    std::string problem;
    Cell c = mapf::kNoCell;
    if (row < 0 || row >= grid_->height() || col < 0 || col >= grid_->width() ||
        !grid_->free(static_cast<int>(row), static_cast<int>(col))) {
      problem = " is an obstacle or off the grid";
    } else {
      c = grid_->cell(static_cast<int>(row), static_cast<int>(col));
      if (occupant_[c] >= 0)
        problem = " is also " + what + "[" + std::to_string(occupant_[c]) + "]";
      else if (component_[c] != component_[goals_[a]])
        problem = ": agent " + std::to_string(a) + " cannot reach its goal " +
                  point_text(grid_->row(goals_[a]), grid_->col(goals_[a]));
    }
    if (!problem.empty()) {
      clear_agents(a);
      throw std::invalid_argument(what + "[" + std::to_string(a) + "] = " + point_text(row, col) +
                                  problem);
    }
    occupant_[c] = a;
    positions_[a] = c;
    position_points_[a] = {static_cast<int32_t>(row), static_cast<int32_t>(col)};
    if (!occupied_.empty()) occupied_[row] |= uint64_t{1} << col;
  }
}

void Context::clear_agents(int count) {
  for (int a = 0; a < count; ++a) occupant_[positions_[a]] = -1;
  if (!occupied_.empty())
    for (int a = 0; a < count; ++a) occupied_[grid_->row(positions_[a])] = 0;
}

bool Context::closer(int agent, Cell from, Cell to) {
  return dense_ ? dense_->closer(agent, from, to) : compact_->closer(agent, from, to);
}

void Context::prepare_slot_tails(const int8_t* history) {
  slot_tails_.resize(goals_.size());
  for (int a = 0; a < num_agents(); ++a) {
    std::array<uint8_t, kSlotTokens - 4>& tail = slot_tails_[a];
    for (int k = 0; k < kHistoryLength; ++k) tail[k] = history_token(history[a * kHistoryLength + k]);
    const Cell p = positions_[a];
    int bits = 0;  // up = 8, down = 4, left = 2, right = 1
    for (int k = 0; k < 4; ++k) {
      Cell n = moves_.neighbour(p, k);
      if (n != mapf::kNoCell && closer(a, p, n)) bits |= 8 >> k;
    }
    tail[kHistoryLength] = static_cast<uint8_t>(kGreedyZero + bits);
  }
}

void Context::window_dense(int agent, uint8_t* tokens) {
  const Dist* distance = dense_->table(agent);
  const int height = grid_->height(), width = grid_->width();
  const auto [prow, pcol] = position_points_[agent];
  const Dist centre = distance[positions_[agent]];
  const int first_col = std::max(pcol - kWindowRadius, 0), last_col = std::min(pcol + kWindowRadius, width - 1);
  uint8_t* out = tokens;
  for (int row = prow - kWindowRadius; row <= prow + kWindowRadius; ++row) {
    if (row < 0 || row >= height) {
      out = std::fill_n(out, kWindowSide, kBlocked);
      continue;
    }
    out = std::fill_n(out, first_col - (pcol - kWindowRadius), kBlocked);
    const Dist* line = distance + static_cast<size_t>(row) * width;
    for (int col = first_col; col <= last_col; ++col) {
      // Obstacles fall at random: a mask, not a branch (which the compiler would keep for a
      // ?:); cost_token is branch-free too.
      const uint8_t blocked = -static_cast<uint8_t>(line[col] == mapf::kUnreachable);
      *out++ = (cost_token(line[col] - centre) & ~blocked) | (kBlocked & blocked);
    }
    out = std::fill_n(out, pcol + kWindowRadius - last_col, kBlocked);
  }
}

void Context::window_compact(int agent, const int32_t* apart, uint8_t* tokens) {
  const Cell p = positions_[agent];
  const int height = grid_->height(), width = grid_->width();
  const int prow = grid_->row(p), pcol = grid_->col(p);
  std::fill_n(tokens, kWindowCells, kBlocked);
  // Window cells within kDirectReach steps read their potential d(cell, goal) - d(p, goal)
  // straight from the table; the others (a detour away) are left for the fill below.
  const CompactGoalTables::Differences difference = compact_->differences_from(agent, p);
  int reachable = 0;  // window cells u can reach
  far_.clear();
  for (int row = std::max(prow - kWindowRadius, 0); row <= std::min(prow + kWindowRadius, height - 1); ++row) {
    for (int col = std::max(pcol - kWindowRadius, 0); col <= std::min(pcol + kWindowRadius, width - 1); ++col) {
      const int index = window_index(row - prow, col - pcol);
      if (apart[index] == WindowDistances::kUnreachable) continue;
      ++reachable;
      if (apart[index] > CompactGoalTables::kDirectReach) {
        far_.push_back(index);
        continue;
      }
      window_potential_[index] = difference(row * width + col);
      tokens[index] = cost_token(window_potential_[index]);
    }
  }
  if (!far_.empty() && !fill_from_window(agent, tokens)) {
    // Some far cell connects to the read ones only outside the window: potentials add up the
    // step differences along any path, and the local patch, or else the whole map, has one.
    potential_[p] = 0;
    auto visit = [&](const Reached& r) {
      const int32_t potential =
          potential_[r.parent] + compact_->step_difference(agent, r.parent, r.cell);
      potential_[r.cell] = potential;
      if (!in_window(r.drow, r.dcol)) return false;
      tokens[window_index(r.drow, r.dcol)] = cost_token(potential);
      return true;
    };
    const int targets = reachable - 1;  // all but the centre
    if (patch_.run(*grid_, p, targets, visit) > 0) search_.run(moves_, p, targets, visit);
  }
}

bool Context::fill_from_window(int agent, uint8_t* tokens) {
  // A far cell next to a known one is one step up or down from it; repeat while that helps.
  const Cell p = positions_[agent];
  const int width = grid_->width();
  auto known = [&](int index) { return tokens[index] != kBlocked; };
  bool progress = true;
  while (progress && !far_.empty()) {
    progress = false;
    for (size_t i = 0; i < far_.size();) {
      const int index = far_[i], wrow = index / kWindowSide, wcol = index % kWindowSide;
      const Cell c = p + (wrow - kWindowRadius) * width + (wcol - kWindowRadius);
      int from = -1;  // a known window neighbour (the grid's neighbours: no wrap-around)
      for (int k = 0; k < 4 && from < 0; ++k) {
        const int nrow = wrow + mapf::kActionDRow[k + 1], ncol = wcol + mapf::kActionDCol[k + 1];
        if (nrow < 0 || nrow >= kWindowSide || ncol < 0 || ncol >= kWindowSide) continue;
        const int n = nrow * kWindowSide + ncol;
        if (moves_.neighbour(c, k) != mapf::kNoCell && known(n)) from = n;
      }
      if (from < 0) {
        ++i;
        continue;
      }
      const Cell f = p + (from / kWindowSide - kWindowRadius) * width + (from % kWindowSide - kWindowRadius);
      window_potential_[index] = window_potential_[from] + compact_->step_difference(agent, f, c);
      tokens[index] = cost_token(window_potential_[index]);
      far_[i] = far_.back();
      far_.pop_back();
      progress = true;
    }
  }
  return far_.empty();
}

void Context::find_neighbours(int agent, const int32_t* apart) {
  const int height = grid_->height(), width = grid_->width();
  const auto [prow, pcol] = position_points_[agent];
  const int first_row = std::max(prow - kWindowRadius, 0), last_row = std::min(prow + kWindowRadius, height - 1);
  const int first_col = std::max(pcol - kWindowRadius, 0), last_col = std::min(pcol + kWindowRadius, width - 1);
  const bool manhattan = rule_ == NeighbourRule::kManhattan;
  auto consider = [&](int row, int col) {
    const int32_t other = occupant_[row * width + col];
    if (other < 0 || other == agent) return;
    const int32_t d = manhattan ? std::abs(row - prow) + std::abs(col - pcol)
                                : apart[window_index(row - prow, col - pcol)];
    if (d != WindowDistances::kUnreachable)
      neighbours_.push_back(static_cast<uint64_t>(d) << 32 | static_cast<uint32_t>(other));
  };
  if (!occupied_.empty()) {  // only the occupied cells of each window row
    const uint64_t columns = mapf::BitGrid::columns(first_col, last_col);
    for (int row = first_row; row <= last_row; ++row)
      for (uint64_t bits = occupied_[row] & columns; bits != 0; bits &= bits - 1) consider(row, __builtin_ctzll(bits));
    return;
  }
  for (int row = first_row; row <= last_row; ++row)
    for (int col = first_col; col <= last_col; ++col) consider(row, col);
}

void Context::write_slots(int agent, uint8_t* tokens, int16_t* adjacency) {
  std::sort(neighbours_.begin(), neighbours_.end());  // by (distance, agent index)
  const int count = std::min(static_cast<int>(neighbours_.size()), kNumSlots);
  const auto [prow, pcol] = position_points_[agent];
  uint8_t* slot = tokens + kSlotsBegin;
  for (int j = 0; j < count; ++j, slot += kSlotTokens) {
    const int other = static_cast<uint32_t>(neighbours_[j]);
    const auto [qrow, qcol] = position_points_[other];
    const auto [grow, gcol] = goal_points_[other];
    slot[0] = offset_token(qrow - prow);
    slot[1] = offset_token(qcol - pcol);
    slot[2] = offset_token(grow - prow);
    slot[3] = offset_token(gcol - pcol);
    std::copy(slot_tails_[other].begin(), slot_tails_[other].end(), slot + 4);
    adjacency[j] = static_cast<int16_t>(other);
  }
  std::fill(slot, tokens + kNumTokens, kPad);
  std::fill(adjacency + count, adjacency + kNumSlots, int16_t{-1});
}

void Context::step(const int64_t* positions, const int8_t* history, uint8_t* tokens,
                   int16_t* adjacency, const std::string& what) {
  place_agents(positions, what);
  struct Clear {
    Context& context;
    ~Clear() { context.clear_agents(context.num_agents()); }
  } clear_on_exit{*this};
  prepare_slot_tails(history);
  // Observers in row-major order of their cells: consecutive searches then touch the same
  // part of the map's buffers (measured 1.3-2x faster steps on 256x256 maps).
  order_.resize(goals_.size());
  std::iota(order_.begin(), order_.end(), 0);
  std::sort(order_.begin(), order_.end(), [&](int a, int b) { return positions_[a] < positions_[b]; });
  for (int u : order_) {
    uint8_t* row = tokens + static_cast<size_t>(u) * kNumTokens;
    // d(p, window cell): the path rule's order and the compact store's window need it; the
    // Manhattan rule on dense tables reads neither, so no window search runs.
    const bool searched = rule_ == NeighbourRule::kPath || !dense_;
    const int32_t* apart = searched ? window_distances_.from(positions_[u]) : nullptr;
    if (dense_)
      window_dense(u, row);
    else
      window_compact(u, apart, row);
    neighbours_.assign(1, static_cast<uint64_t>(u));  // the observer itself, distance 0
    find_neighbours(u, apart);
    write_slots(u, row, adjacency + static_cast<size_t>(u) * kNumSlots);
  }
}

void Context::tokenize(const int64_t* positions, const int8_t* history, uint8_t* tokens,
                       int16_t* adjacency) {
  for (int i = 0; i < num_agents() * kHistoryLength; ++i)
    if (history[i] < -1 || history[i] >= mapf::kNumActions)
      throw std::invalid_argument("history[" + std::to_string(i / kHistoryLength) + ", " +
                                  std::to_string(i % kHistoryLength) + "] = " +
                                  std::to_string(history[i]) + " is not an action id (-1..4)");
  step(positions, history, tokens, adjacency, "positions");
}

void Context::tokenize_trajectory(const int64_t* paths, int steps, uint8_t* tokens,
                                  int16_t* adjacency, uint8_t* actions) {
  const size_t n = goals_.size(), stride = 2 * n;
  std::vector<int8_t> history(n * kHistoryLength, -1);  // rolled forward one move per step
  for (int t = 0; t <= steps; ++t) {
    const int64_t* now = paths + t * stride;
    const std::string what = "paths[" + std::to_string(t) + "]";
    if (t == steps) {  // the last positions are checked, not tokenized
      place_agents(now, what);
      clear_agents(num_agents());
      break;
    }
    step(now, history.data(), tokens + t * n * kNumTokens, adjacency + t * n * kNumSlots, what);
    uint8_t* taken = actions + t * n;
    mapf::moves_between(now, now + stride, n, taken, t);
    for (size_t a = 0; a < n; ++a) {
      int8_t* h = history.data() + a * kHistoryLength;
      std::copy(h + 1, h + kHistoryLength, h);
      h[kHistoryLength - 1] = static_cast<int8_t>(taken[a]);
    }
  }
}

void Context::tokenize_steps(const int64_t* paths, int total, const int64_t* steps, int count,
                             uint8_t* tokens, int16_t* adjacency, uint8_t* actions) {
  const size_t n = goals_.size(), stride = 2 * n;
  std::vector<int8_t> history(n * kHistoryLength), move(n);
  for (int i = 0; i < count; ++i) {
    const int64_t t = steps[i];
    if (t < 0 || t >= total)
      throw std::invalid_argument("steps[" + std::to_string(i) + "] = " + std::to_string(t) +
                                  " is not a step of the plan (0.." + std::to_string(total - 1) + ")");
    for (int k = 0; k < kHistoryLength; ++k) {  // entry k: the move from t - 5 + k on
      const int64_t from = t - kHistoryLength + k;
      if (from >= 0) mapf::moves_between(paths + from * stride, paths + (from + 1) * stride, n, move.data(), from);
      for (size_t a = 0; a < n; ++a) history[a * kHistoryLength + k] = from < 0 ? int8_t{-1} : move[a];
    }
    step(paths + t * stride, history.data(), tokens + i * n * kNumTokens, adjacency + i * n * kNumSlots,
         "paths[" + std::to_string(t) + "]");
    mapf::moves_between(paths + t * stride, paths + (t + 1) * stride, n, actions + i * n, t);
  }
}

}  // namespace tokenizer
