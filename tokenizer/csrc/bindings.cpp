// tokenizer._native: the C++ tokenizer. The Python wrapper (tokenizer/context.py) normalises
// dtypes and shapes; everything that needs a loop over agents is checked here.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <memory>
#include <vector>

#include "context.hpp"
#include "plan_tokens.hpp"
#include "mapf/bind_arrays.hpp"
#include "mapf/components.hpp"
#include "mapf/moves.hpp"

namespace nb = nanobind;
using namespace tokenizer;

namespace {

using HistoryArray = nb::ndarray<const int8_t, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using StepsArray = nb::ndarray<const int64_t, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
template <class T>
using Column = nb::ndarray<const T, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
template <class T>
using Pairs = nb::ndarray<const T, nb::ndim<2>, nb::shape<-1, 2>, nb::c_contig, nb::device::cpu>;

// An output buffer that becomes a numpy array owning it (freed if an exception comes first).
template <class T>
class OutputArray {
 public:
  explicit OutputArray(std::vector<size_t> shape) : shape_(std::move(shape)) {
    size_t count = 1;
    for (size_t s : shape_) count *= s;
    data_.reset(new T[count]);
  }
  T* data() { return data_.get(); }
  nb::ndarray<nb::numpy, T> to_numpy() {
    T* data = data_.release();
    nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); });
    return nb::ndarray<nb::numpy, T>(data, shape_.size(), shape_.data(), owner);
  }

 private:
  std::vector<size_t> shape_;
  std::unique_ptr<T[]> data_;
};

GoalStore parse_store(const std::string& name, bool shared, size_t agents, size_t cells) {
  if (name == "dense") return GoalStore::kDense;
  if (name == "compact") return GoalStore::kCompact;
  if (name == "auto") return shared ? GoalStore::kDense : automatic_store(agents, cells);
  throw std::invalid_argument("goal_tables must be 'auto', 'dense' or 'compact', got '" + name + "'");
}

NeighbourRule parse_rule(const std::string& name) {
  if (name == "path") return NeighbourRule::kPath;
  if (name == "manhattan") return NeighbourRule::kManhattan;
  throw std::invalid_argument("neighbours must be 'path' or 'manhattan', got '" + name + "'");
}

const char* rule_name(NeighbourRule rule) { return rule == NeighbourRule::kPath ? "path" : "manhattan"; }

void check_shape(const char* what, size_t rows, size_t columns, size_t expected_rows,
                 size_t expected_columns) {
  if (rows != expected_rows || columns != expected_columns)
    throw std::invalid_argument(std::string(what) + " has shape [" + std::to_string(rows) + ", " +
                                std::to_string(columns) + "], expected [" +
                                std::to_string(expected_rows) + ", " +
                                std::to_string(expected_columns) + "]");
}

void check_paths(const Context& c, const mapf::bind::PathsArray& paths) {
  if (paths.shape(0) < 1 || paths.shape(1) != static_cast<size_t>(c.num_agents()) || paths.shape(2) != 2)
    throw std::invalid_argument("paths has shape [" + std::to_string(paths.shape(0)) + ", " +
                                std::to_string(paths.shape(1)) + ", " + std::to_string(paths.shape(2)) +
                                "], expected [T + 1, " + std::to_string(c.num_agents()) + ", 2]");
}

}  // namespace

NB_MODULE(_native, m) {
  m.doc() = "Native core of the tokenizer: observation tokens and communication adjacency.";
  nb::module_::import_("mapf._native");  // registers mapf.DistanceTable, which Context accepts

  nb::class_<Context>(m, "Context",
                      "Tokenizer of one instance: a map and the goals of its N agents.")
      .def(
          "__init__",
          [](Context* self, const mapf::bind::GridArray& grid, const mapf::bind::PointsArray& goals,
             mapf::DistanceTable* distances, const std::string& goal_tables, const std::string& neighbours) {
            const NeighbourRule rule = parse_rule(neighbours);
            auto g = mapf::bind::grid_from_array(grid);
            auto cells = mapf::bind::cells_from_points(*g, goals, "goals");
            GoalStore store = parse_store(goal_tables, distances != nullptr, cells.size(), g->size());
            new (self) Context(g, std::move(cells), distances, store, rule);
          },
          nb::arg("grid"), nb::arg("goals"), nb::arg("distances").none(),
          nb::arg("goal_tables") = "auto", nb::arg("neighbours") = "path", nb::keep_alive<1, 4>())
      .def_prop_ro("num_agents", &Context::num_agents)
      .def_prop_ro("goal_tables",
                   [](const Context& c) { return c.store() == GoalStore::kDense ? "dense" : "compact"; })
      .def_prop_ro("neighbours", [](const Context& c) { return rule_name(c.neighbour_rule()); })
      .def_prop_ro("goal_table_bytes", &Context::goal_table_bytes)
      .def_prop_ro("window_distance_bytes", &Context::window_distance_bytes)
      .def(
          "tokenize",
          [](Context& c, const mapf::bind::PointsArray& positions, const HistoryArray& history) {
            const size_t n = c.num_agents();
            check_shape("positions", positions.shape(0), positions.shape(1), n, 2);
            check_shape("history", history.shape(0), history.shape(1), n, kHistoryLength);
            OutputArray<uint8_t> tokens({n, kNumTokens});
            OutputArray<int16_t> adjacency({n, kNumSlots});
            c.tokenize(positions.data(), history.data(), tokens.data(), adjacency.data());
            return nb::make_tuple(tokens.to_numpy(), adjacency.to_numpy());
          },
          nb::arg("positions"), nb::arg("history"))
      .def(
          "tokenize_trajectory",
          [](Context& c, const mapf::bind::PathsArray& paths) {
            check_paths(c, paths);
            const size_t steps = paths.shape(0) - 1, n = c.num_agents();
            OutputArray<uint8_t> tokens({steps, n, kNumTokens});
            OutputArray<int16_t> adjacency({steps, n, kNumSlots});
            OutputArray<uint8_t> actions({steps, n});
            c.tokenize_trajectory(paths.data(), static_cast<int>(steps), tokens.data(),
                                  adjacency.data(), actions.data());
            return nb::make_tuple(tokens.to_numpy(), adjacency.to_numpy(), actions.to_numpy());
          },
          nb::arg("paths"))
      .def(
          "tokenize_steps",
          [](Context& c, const mapf::bind::PathsArray& paths, const StepsArray& steps) {
            check_paths(c, paths);
            const size_t count = steps.shape(0), n = c.num_agents();
            OutputArray<uint8_t> tokens({count, n, kNumTokens});
            OutputArray<int16_t> adjacency({count, n, kNumSlots});
            OutputArray<uint8_t> actions({count, n});
            c.tokenize_steps(paths.data(), static_cast<int>(paths.shape(0) - 1), steps.data(),
                             static_cast<int>(count), tokens.data(), adjacency.data(), actions.data());
            return nb::make_tuple(tokens.to_numpy(), adjacency.to_numpy(), actions.to_numpy());
          },
          nb::arg("paths"), nb::arg("steps"));

  m.def(
      "tokenize_samples",
      [](const Pairs<int16_t>& map_shape, const Column<uint8_t>& map_bits, const Column<int64_t>& map_ptr,
         const Pairs<int16_t>& starts, const Pairs<int16_t>& goals, const Column<int64_t>& agent_ptr,
         const Column<uint8_t>& moves, const Column<int64_t>& moves_ptr, const StepsArray& sample_instance,
         const StepsArray& sample_t, const std::string& neighbours) {
        const NeighbourRule rule = parse_rule(neighbours);
        const size_t instances = map_shape.shape(0), count = sample_instance.shape(0);
        for (const auto* pointer : {&map_ptr, &agent_ptr, &moves_ptr})
          if (pointer->shape(0) != instances + 1)
            throw std::invalid_argument("a pointer array has " + std::to_string(pointer->shape(0)) +
                                        " entries for " + std::to_string(instances) + " instances");
        if (goals.shape(0) != starts.shape(0) || sample_t.shape(0) != count)
          throw std::invalid_argument("goals and starts, sample_instance and sample_t must have equal lengths");
        const PlanArrays plans{map_shape.data(), map_bits.data(), map_ptr.data(),  starts.data(),
                               goals.data(),     agent_ptr.data(), moves.data(),   moves_ptr.data(),
                               instances,        map_bits.shape(0), starts.shape(0), moves.shape(0)};
        const size_t rows = sample_rows(plans, sample_instance.data(), sample_t.data(), count);
        OutputArray<uint8_t> tokens({rows, kNumTokens});
        OutputArray<int16_t> adjacency({rows, kNumSlots});
        tokenize_samples(plans, sample_instance.data(), sample_t.data(), count, tokens.data(), adjacency.data(),
                         rule);
        return nb::make_tuple(tokens.to_numpy(), adjacency.to_numpy());
      },
      nb::arg("map_shape"), nb::arg("map_bits"), nb::arg("map_ptr"), nb::arg("starts"), nb::arg("goals"),
      nb::arg("agent_ptr"), nb::arg("moves"), nb::arg("moves_ptr"), nb::arg("sample_instance"),
      nb::arg("sample_t"), nb::arg("neighbours") = "path",
      "Tokens [R, 256] and adjacency [R, 13] of schema v2 samples from a shard's plan arrays "
      "(storage.plans.PLAN_ARRAYS), one context per run of samples of an instance, each with "
      "neighbour rule `neighbours` ('path' or 'manhattan').");

  m.def(
      "_window_distances",
      [](const mapf::bind::GridArray& grid, const mapf::bind::PointsArray& sources) {
        auto g = mapf::bind::grid_from_array(grid);
        const std::vector<mapf::Cell> cells = mapf::bind::cells_from_points(*g, sources, "sources");
        const mapf::MoveTable moves(*g);
        const std::vector<int32_t> component = mapf::connected_components(moves);
        WindowDistances distances(*g, moves, component);
        OutputArray<int32_t> out({cells.size(), kWindowSide, kWindowSide});
        for (size_t i = 0; i < cells.size(); ++i) {
          const int32_t* row = distances.from(cells[i]);
          for (int k = 0; k < kWindowCells; ++k)
            out.data()[i * kWindowCells + k] = row[k] == WindowDistances::kUnreachable ? -1 : row[k];
        }
        return out.to_numpy();
      },
      nb::arg("grid"), nb::arg("sources"),
      "Test hook: exact distances from each source to its 11x11 window cells, -1 unreachable.");

  m.attr("VOCAB_SIZE") = kVocabSize;
  m.attr("PAD") = kPad;
  m.attr("NUM_TOKENS") = kNumTokens;
  m.attr("NUM_SLOTS") = kNumSlots;
}
