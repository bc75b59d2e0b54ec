"""The LightningModule on synthetic batches: schedule, weight decay groups, learning, bf16 on CPU."""

from __future__ import annotations

import lightning as L
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from training.config import ClosedLoopConfig, FitConfig, build_config
from training.model import LCMAPF
from training.module import LCMAPFModule, parameter_groups, warmup_cosine_lr
from training_synthetic import collate_samples, labelled_sample, tiny_model_config

def rule_batch(rng: np.random.Generator, agents: list[int]) -> dict[str, torch.Tensor]:
    samples = [labelled_sample(rng, n) for n in agents]
    batch = collate_samples([(obs, adj) for obs, adj, _ in samples])
    batch["action"] = torch.from_numpy(np.concatenate([action for _, _, action in samples]))
    return batch


def test_learning_rate_warms_up_linearly_then_decays_by_cosine_to_the_minimum():
    lr, low, warmup, decay = 6e-4, 6e-5, 100, 1000
    rates = np.array([warmup_cosine_lr(step, lr, low, warmup, decay) for step in range(1200)])
    assert rates[0] < lr / 50 and rates[warmup - 1] == pytest.approx(lr * warmup / (warmup + 1))
    assert np.all(np.diff(rates[:warmup]) > 0) and np.allclose(np.diff(rates[:warmup]), lr / (warmup + 1))
    assert rates[warmup] == pytest.approx(lr) and np.all(np.diff(rates[warmup:decay]) < 0)
    assert rates[(warmup + decay) // 2] == pytest.approx((lr + low) / 2)
    assert np.all(rates[decay:] == low)


def test_weight_decay_applies_to_matrices_only():
    model = LCMAPF(tiny_model_config())
    decayed, plain = parameter_groups(model, 0.1)
    assert decayed["weight_decay"] == 0.1 and plain["weight_decay"] == 0.0
    assert all(p.ndim >= 2 for p in decayed["params"]) and all(p.ndim < 2 for p in plain["params"])
    grouped = {id(p) for group in (decayed, plain) for p in group["params"]}
    assert grouped == {id(p) for p in model.parameters()} and len(grouped) == len(list(model.parameters()))
    assert any(p is model.decoder.slot_embedding.weight for p in decayed["params"])
    assert any(p is model.encoder.blocks[0].attn.lambdas for p in plain["params"])


def quick_config(**trainer) -> FitConfig:
    config = build_config({
        "model": tiny_model_config().to_dict(),
        "optim": {"lr": 1e-3, "min_lr": 1e-4, "warmup_steps": 5},
        "trainer": {"max_steps": 40, "accumulate_grad_batches": 2, "precision": "32-true", **trainer},
    })
    return config


def module_of(config: FitConfig) -> LCMAPFModule:
    """The LightningModule of a run's settings: the model, optimiser and loss sections."""
    return LCMAPFModule(config.model, config.optim, config.loss)


def run_trainer(config: FitConfig, batches: list[dict], tmp_path, **trainer) -> tuple[L.Trainer, LCMAPFModule]:
    module = module_of(config)
    fit = L.Trainer(max_steps=config.trainer.max_steps, accelerator="cpu", devices=1, logger=False,
                    enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                    accumulate_grad_batches=config.trainer.accumulate_grad_batches, gradient_clip_val=1.0,
                    precision=config.trainer.precision, default_root_dir=tmp_path, **trainer)
    fit.fit(module, DataLoader(batches, batch_size=None, shuffle=False))
    return fit, module


def evaluate(module: LCMAPFModule, batches: list[dict]) -> tuple[float, float]:
    module.eval()
    with torch.no_grad():
        losses, hits, rows = [], 0, 0
        for batch in batches:
            loss, logits = module._loss(batch)
            losses.append(loss.item())
            hits += (logits.argmax(1) == batch["action"].long()).sum().item()
            rows += len(batch["action"])
    return float(np.mean(losses)), hits / rows


@pytest.mark.heavy
def test_overfits_a_tiny_dataset_on_cpu(tmp_path):
    rng = np.random.default_rng(0)
    batches = [rule_batch(rng, [5, 7, 4]) for _ in range(4)]
    torch.manual_seed(0)
    config = quick_config(max_steps=30)
    start_loss, start_accuracy = evaluate(module_of(config), batches)
    torch.manual_seed(0)
    _, module = run_trainer(config, batches, tmp_path)
    loss, accuracy = evaluate(module, batches)
    assert loss < 0.3 * start_loss, (start_loss, loss)
    assert accuracy > 0.9 and accuracy > start_accuracy + 0.4, (start_accuracy, accuracy)


def test_bf16_mixed_trains_on_cpu_and_logs_step_metrics(tmp_path):
    rng = np.random.default_rng(1)
    batches = [rule_batch(rng, [3, 6]) for _ in range(4)]
    config = quick_config(max_steps=3, precision="bf16-mixed")
    fit, module = run_trainer(config, batches, tmp_path, log_every_n_steps=1)
    assert fit.global_step == 3
    metrics = fit.logged_metrics
    for tag in ("train/loss", "train/accuracy", "train/accuracy_wait", "train/grad_norm", "train/lr"):
        assert tag in metrics, tag
    assert torch.isfinite(metrics["train/loss"]) and metrics["train/grad_norm"] > 0
    assert all(p.dtype == torch.float32 for p in module.parameters())  # mixed: master weights stay fp32


@pytest.mark.parametrize("sample, tag", [(False, "closed_loop/success_rate"), (True, "closed_loop/success_rate_sampled")])
def test_closed_loop_hook_calls_the_evaluation_function_every_k_steps(tmp_path, monkeypatch, sample, tag):
    from lightning.pytorch.loggers import Logger

    import training.callbacks
    from training.fitting import closed_loop_instances
    from training.policy import ModelPolicy

    class Recorder(Logger):
        name, version = "recorder", 0
        logged: list = []

        def log_metrics(self, metrics, step):
            self.logged.append((step, metrics))

        def log_hyperparams(self, *args, **kwargs):
            pass

    calls = []

    def success_rate(player, instances):
        calls.append((type(player), len(instances), player.sample))
        return 0.25

    monkeypatch.setattr(training.callbacks, "success_rate", success_rate)
    settings = ClosedLoopConfig(instances=2, map_type="random", agents=4, seed=5)
    hook = training.callbacks.ClosedLoopSuccess(2, lambda: closed_loop_instances(settings), sample=sample)
    rng = np.random.default_rng(2)
    config = quick_config(max_steps=5)
    recorder = Recorder()
    fit = L.Trainer(max_steps=5, accelerator="cpu", logger=recorder, callbacks=[hook], enable_checkpointing=False,
                    enable_progress_bar=False, enable_model_summary=False, accumulate_grad_batches=2,
                    log_every_n_steps=100, default_root_dir=tmp_path)
    fit.fit(module_of(config), DataLoader([rule_batch(rng, [3, 4]) for _ in range(4)], batch_size=None))
    assert calls == [(ModelPolicy, 2, sample), (ModelPolicy, 2, sample)]  # after optimizer steps 2 and 4
    assert [(step, m) for step, m in recorder.logged if tag in m] == [(2, {tag: 0.25}), (4, {tag: 0.25})]
    instance = closed_loop_instances(settings)[0]
    assert instance.starts.shape == instance.goals.shape == (4, 2)


def test_a_second_ctrl_c_interrupts_at_once(tmp_path):
    import signal

    from training.callbacks import LastCheckpoint

    stop = LastCheckpoint(tmp_path / "last.ckpt")
    stop._request(signal.SIGINT, None)
    assert stop.requested == "SIGINT"  # the first one only asks for a save at the step's end
    with pytest.raises(KeyboardInterrupt):
        stop._request(signal.SIGINT, None)
