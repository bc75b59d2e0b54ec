"""The benchmark helpers: the machine line (what tells two CPUs of one model name apart) and the
verdicts against issue 16's targets (met or missed, by the right factor)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import benchlib  # noqa: E402
import pipeline_bench as bench_pipeline  # noqa: E402
import storage_bench as bench_storage  # noqa: E402


def test_against_target_names_the_factor_past_or_short_of_it():
    assert benchlib.against_target(2_555, 2_000) == "met (1.28x)"
    assert benchlib.against_target(916, 2_000) == "missed 2.2x"
    assert benchlib.against_target(3.2, 24, at_least=False) == "met (7.50x)"
    assert benchlib.against_target(76.2, 24, at_least=False) == "missed 3.2x"
    assert benchlib.against_target(0, 2_000) == "missed (nothing measured)"


def test_storage_judges_sizes_and_one_core_reads():
    writes = [{"format": "zarr v2", "bytes_per_row": 3.2}, {"format": "zarr", "bytes_per_row": 76.0},
              {"format": "webdataset", "bytes_per_row": 415.0}]  # plain tokens by design: no size target
    reads = [{"format": "zarr v2", "workers": 0, "rows_per_cpu_s": 250_000.0},
             {"format": "zarr v2", "workers": 2, "rows_per_cpu_s": 900_000.0}]
    verdicts = {v["what"]: v["verdict"] for v in bench_storage.targets(writes, reads, [])}
    assert verdicts == {"zarr v2: bytes per agent row": "met (7.50x)", "zarr: bytes per agent row": "missed 3.2x",
                        "zarr v2: read, rows per CPU-s": "missed 4.0x"}  # the 2-worker read is not one core's


def test_pipeline_judges_every_run_per_worker_and_per_cpu_second():
    rows = [{"budget": "3000", "workers": 1, "rows_per_core_second": 2_555.0, "rows_per_cpu_second": 2_907.0},
            {"budget": "10000", "workers": 2, "rows_per_core_second": 916.0, "rows_per_cpu_second": 1_900.0}]
    lines = bench_pipeline.target_lines(rows, "configs/generate/lcmapf.yaml", 0.2)
    assert "wait cap 0.2" in lines[0] and len(lines) == 3
    assert rows[0]["target"] == {"per_worker_second": "met (1.28x)", "per_cpu_second": "met (1.45x)"}
    assert rows[1]["target"] == {"per_worker_second": "missed 2.2x", "per_cpu_second": "missed 1.1x"}


def test_the_machine_line_names_family_model_and_instruction_sets():
    zen5 = {"cpu": "AMD EPYC", "cpu_family": "26", "cpu_model": "2", "isa": ["avx2", "avx512f"], "cores": 2}
    assert benchlib.machine_text(zen5) == "AMD EPYC (family 26, model 2; avx2, avx512f), 2 cores"
    assert benchlib.machine_text({"cpu": "unknown CPU", "cores": 2}) == "unknown CPU, 2 cores"  # no lscpu
    here = benchlib.machine()
    assert set(here["isa"]) <= set(benchlib.ISA_FLAGS) and here["cores"] >= 1
