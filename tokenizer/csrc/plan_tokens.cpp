#include "plan_tokens.hpp"

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "context.hpp"
#include "mapf/grid.hpp"
#include "mapf/moves.hpp"

namespace tokenizer {

namespace {

std::invalid_argument instance_error(size_t i, const std::string& what) {
  return std::invalid_argument("instance " + std::to_string(i) + ": " + what);
}

// One instance's slices, checked against each other and against the arrays' lengths.
struct InstanceView {
  int height, width;
  size_t first_agent, agents, steps;
  const uint8_t* bits;
  const uint8_t* moves;
};

InstanceView view(const PlanArrays& p, size_t i) {
  InstanceView v{p.map_shape[2 * i], p.map_shape[2 * i + 1], 0, 0, 0, nullptr, nullptr};
  const int64_t map_first = p.map_ptr[i], map_end = p.map_ptr[i + 1];
  const int64_t agent_first = p.agent_ptr[i], agent_end = p.agent_ptr[i + 1];
  const int64_t move_first = p.moves_ptr[i], move_end = p.moves_ptr[i + 1];
  if (v.height < 1 || v.width < 1 || map_first < 0 || map_end > static_cast<int64_t>(p.map_bytes) ||
      map_end - map_first != (int64_t{v.height} * v.width + 7) / 8)
    throw instance_error(i, "its map's bits disagree with its shape");
  if (agent_first < 0 || agent_end <= agent_first || agent_end > static_cast<int64_t>(p.agents) ||
      move_first < 0 || move_end > static_cast<int64_t>(p.move_count) || move_end <= move_first ||
      (move_end - move_first) % (agent_end - agent_first) != 0)
    throw instance_error(i, "its agents and moves disagree");
  v.first_agent = static_cast<size_t>(agent_first);
  v.agents = static_cast<size_t>(agent_end - agent_first);
  v.steps = static_cast<size_t>(move_end - move_first) / v.agents;
  v.bits = p.map_bits + map_first;
  v.moves = p.moves + move_first;
  return v;
}

void check_instance_index(const PlanArrays& p, int64_t i) {
  if (i < 0 || static_cast<size_t>(i) >= p.instances)
    throw std::invalid_argument("a sample asks for instance " + std::to_string(i) + "; the shard has " +
                                std::to_string(p.instances));
}

std::shared_ptr<const mapf::Grid> unpack_map(const InstanceView& v) {
  std::vector<uint8_t> blocked(static_cast<size_t>(v.height) * v.width);
  for (size_t c = 0; c < blocked.size(); ++c) blocked[c] = (v.bits[c >> 3] >> (7 - (c & 7))) & 1;
  return std::make_shared<const mapf::Grid>(v.height, v.width, std::move(blocked));
}

// (steps + 1) x N (row, col) pairs: the starts, then after every move.
std::vector<int64_t> replay(const PlanArrays& p, const InstanceView& v, size_t i) {
  const size_t n = v.agents;
  std::vector<int64_t> paths((v.steps + 1) * n * 2);
  for (size_t a = 0; a < n; ++a) {
    paths[2 * a] = p.starts[2 * (v.first_agent + a)];
    paths[2 * a + 1] = p.starts[2 * (v.first_agent + a) + 1];
  }
  for (size_t t = 0; t < v.steps; ++t)
    for (size_t a = 0; a < n; ++a) {
      const uint8_t move = v.moves[t * n + a];
      if (move >= mapf::kNumActions)
        throw instance_error(i, "agent " + std::to_string(a) + "'s move at step " + std::to_string(t) + " is " +
                                    std::to_string(move) + ", not an action id 0.." +
                                    std::to_string(mapf::kNumActions - 1));
      const int64_t* from = &paths[(t * n + a) * 2];
      int64_t* to = &paths[((t + 1) * n + a) * 2];
      to[0] = from[0] + mapf::kActionDRow[move];
      to[1] = from[1] + mapf::kActionDCol[move];
    }
  return paths;
}

}  // namespace

size_t sample_rows(const PlanArrays& plans, const int64_t* sample_instance, const int64_t* sample_t,
                   size_t count) {
  size_t rows = 0;
  for (size_t s = 0; s < count; ++s) {
    check_instance_index(plans, sample_instance[s]);
    const InstanceView v = view(plans, static_cast<size_t>(sample_instance[s]));
    if (sample_t[s] < 0 || static_cast<size_t>(sample_t[s]) >= v.steps)
      throw instance_error(static_cast<size_t>(sample_instance[s]),
                           "a sample asks for step " + std::to_string(sample_t[s]) + "; the plan has " +
                               std::to_string(v.steps));
    rows += v.agents;
  }
  return rows;
}

void tokenize_samples(const PlanArrays& plans, const int64_t* sample_instance, const int64_t* sample_t,
                      size_t count, uint8_t* tokens, int16_t* adjacency, NeighbourRule rule) {
  std::vector<uint8_t> actions;  // tokenize_steps writes the next moves too; not needed here
  for (size_t first = 0; first < count;) {
    size_t end = first + 1;
    while (end < count && sample_instance[end] == sample_instance[first]) ++end;
    check_instance_index(plans, sample_instance[first]);
    const size_t i = static_cast<size_t>(sample_instance[first]);
    const InstanceView v = view(plans, i);
    std::vector<mapf::Cell> goals(v.agents);
    auto grid = unpack_map(v);
    for (size_t a = 0; a < v.agents; ++a) {
      const int row = plans.goals[2 * (v.first_agent + a)], col = plans.goals[2 * (v.first_agent + a) + 1];
      if (!grid->free(row, col)) throw instance_error(i, "agent " + std::to_string(a) + "'s goal is not a free cell");
      goals[a] = grid->cell(row, col);
    }
    const std::vector<int64_t> paths = replay(plans, v, i);
    const GoalStore store = automatic_store(v.agents, static_cast<size_t>(grid->size()));
    Context context(std::move(grid), std::move(goals), nullptr, store, rule);
    actions.resize((end - first) * v.agents);
    try {
      context.tokenize_steps(paths.data(), static_cast<int>(v.steps), sample_t + first, static_cast<int>(end - first),
                             tokens, adjacency, actions.data());
    } catch (const std::invalid_argument& error) {
      throw instance_error(i, error.what());
    }
    tokens += (end - first) * v.agents * kNumTokens;
    adjacency += (end - first) * v.agents * kNumSlots;
    first = end;
  }
}

}  // namespace tokenizer
