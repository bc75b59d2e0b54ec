"""The MAPF world: grids, maps, instances, the POGEMA simulator, metrics and plan validation."""

from mapf._native import DistanceTable
from mapf.generators import MAP_GENERATORS, benchmark_map_hashes, generate_map, is_benchmark_map
from mapf.grid import ACTION_DELTAS, ACTION_NAMES, NUM_ACTIONS, Grid, GridLike, as_grid, map_hash
from mapf.instances import DEFAULT_EPISODE_STEPS, Instance, check_instance, sample_instance
from mapf.movingai import read_movingai_map, read_movingai_scen, write_movingai_map, write_movingai_scen
from mapf.paths import (InvalidPlan, LowerBounds, actions_from_paths, arrival_times, lower_bounds, makespan,
                        moves_between, soc, start_distances, sum_of_loss, validate_plan)
from mapf.pogema_files import (PogemaSuite, Scenario, load_pogema_maps, load_pogema_scenarios, load_pogema_suite,
                               save_pogema_maps, save_pogema_scenarios)
from mapf.simulator import Simulator

__all__ = [
    "ACTION_DELTAS", "DEFAULT_EPISODE_STEPS", "DistanceTable", "Grid", "GridLike", "Instance", "InvalidPlan",
    "LowerBounds", "MAP_GENERATORS", "PogemaSuite", "Scenario", "Simulator", "actions_from_paths",
    "arrival_times", "as_grid", "benchmark_map_hashes", "check_instance", "generate_map", "is_benchmark_map",
    "load_pogema_maps", "load_pogema_scenarios", "load_pogema_suite", "lower_bounds", "makespan", "map_hash",
    "moves_between", "read_movingai_map", "read_movingai_scen", "sample_instance", "save_pogema_maps",
    "save_pogema_scenarios", "soc", "start_distances", "sum_of_loss", "validate_plan", "write_movingai_map",
    "write_movingai_scen",
]
