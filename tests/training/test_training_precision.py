"""`trainer.precision: auto`: bf16-mixed only where the device multiplies bf16 natively (a CUDA
device with bf16, a CPU with AMX or AVX512-BF16), else 32-true; the choice is printed and an
explicit bf16 on a CPU that emulates it gets one warning line."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import yaml

from training import precision
from training.cli import main
from training.config import build_config, load_settings
from training.precision import choose_precision, cpu_flags, device_of, native_bf16, resolve_precision
from training_synthetic import tiny_model_config

REPO = Path(__file__).resolve().parents[2]
ZEN3 = frozenset({"fpu", "sse2", "avx", "avx2", "fma"})  # an AMD EPYC Zen 3: no bf16 instructions


@pytest.mark.parametrize("flags, expected", [
    (ZEN3, "32-true"),
    (ZEN3 | {"avx512f"}, "32-true"),  # AVX-512 without its BF16 extension: still emulated
    (ZEN3 | {"avx512f", "avx512_bf16"}, "bf16-mixed"),  # Zen 4, Cooper Lake
    (ZEN3 | {"amx_bf16", "amx_tile"}, "bf16-mixed"),  # Sapphire Rapids
])
def test_auto_on_a_cpu_follows_its_bf16_instructions(flags, expected):
    choice = choose_precision("auto", "cpu", flags)
    assert choice.precision == expected and choice.warning is None
    assert choice.note.startswith(f"precision: {expected} (auto: ")


def test_an_explicit_bf16_on_a_cpu_without_it_warns_once():
    choice = choose_precision("bf16-mixed", "cpu", ZEN3)
    assert choice.precision == "bf16-mixed"  # what was asked for is kept
    assert choice.warning is not None and len(choice.warning.splitlines()) == 1
    assert "bf16-mixed" in choice.warning and "32-true" in choice.warning
    assert choose_precision("bf16-true", "cpu", ZEN3).warning is not None
    assert choose_precision("bf16-mixed", "cpu", ZEN3 | {"amx_bf16"}).warning is None
    assert choose_precision("32-true", "cpu", ZEN3).warning is None


def fake_cuda(monkeypatch, available: bool, name: str = "NVIDIA H100 80GB HBM3", bf16: bool = True) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: available)
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda *_: name)
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda including_emulation=True: bf16)


def test_auto_on_cuda_needs_a_card_with_bf16(monkeypatch):
    fake_cuda(monkeypatch, True)
    choice = choose_precision("auto", "cuda")
    assert choice.precision == "bf16-mixed" and "NVIDIA H100" in choice.note
    fake_cuda(monkeypatch, True, "Tesla V100", bf16=False)
    assert choose_precision("auto", "cuda").precision == "32-true"
    fake_cuda(monkeypatch, False)
    assert choose_precision("auto", "cuda").precision == "32-true"
    assert choose_precision("bf16-mixed", "cuda").warning is None  # the GPU path is Lightning's own


def test_the_accelerator_setting_names_the_device(monkeypatch):
    assert device_of("cpu") == "cpu" and device_of("gpu") == "cuda" and device_of("cuda") == "cuda"
    fake_cuda(monkeypatch, True)
    assert device_of("auto") == "cuda"
    fake_cuda(monkeypatch, False)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)
    assert device_of("auto") == "cpu"
    assert native_bf16("mps")[0] is False  # auto never picks bf16 on a device it cannot check


def test_cpu_flags_read_the_first_processor(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu avx2 amx_bf16\n\n"
                       "processor\t: 1\nflags\t\t: fpu\n")
    assert cpu_flags(cpuinfo) == {"fpu", "avx2", "amx_bf16"}
    assert cpu_flags(tmp_path / "missing") == frozenset()


def test_resolve_prints_the_choice_and_the_warning(capsys, monkeypatch):
    monkeypatch.setattr(precision, "cpu_flags", lambda: ZEN3)
    assert resolve_precision("auto", "cpu") == "32-true"
    out, err = capsys.readouterr()
    assert out.startswith("precision: 32-true (auto: ") and err == ""
    assert resolve_precision("bf16-mixed", "cpu") == "bf16-mixed"
    out, err = capsys.readouterr()
    assert out.startswith("precision: bf16-mixed") and len(err.strip().splitlines()) == 1
    assert err.startswith("warning: ")


def test_auto_is_the_default_and_the_paper_config_uses_it():
    assert build_config().trainer.precision == "auto"
    assert load_settings(REPO / "configs" / "train" / "lcmapf-3m.yaml").trainer.precision == "auto"


def test_fit_prints_its_precision_in_the_first_lines(capsys, tmp_path, dataset):
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump({
        "name": "tiny", "model": tiny_model_config().to_dict(),
        "data": {"batch_size": 2, "num_workers": 0, "shuffle_buffer": 8},
        "trainer": {"max_steps": 1, "accelerator": "cpu", "threads": 1},  # precision: the default
        "validation": {"every_n_steps": 0}, "checkpoint": {"every_n_steps": 0}}))
    assert main(["fit", "--config", str(config), "--data", str(dataset), "--run-dir", str(tmp_path / "runs")]) == 0
    expected = choose_precision("auto", "cpu")
    lines = capsys.readouterr().out.splitlines()
    assert expected.note in lines[:3], lines[:3]
