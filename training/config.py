"""Training configuration: the settings of `training fit`, on the shared configuration layer.

`FitConfig` is one frozen dataclass of sections (`model`, `loss`, `optim`, `data`, `trainer`,
`validation`, `checkpoint`, `closed_loop`) whose fields carry their checks; `load_settings`
resolves a YAML file, `--set` and the flags into it with `mapf.config` (one-line errors naming
the file and line, `--set` or the flag). `FitConfig.to_dict()` is the plain nested form that
checkpoints, hparams.yaml and run identities store, and `FitConfig.from_dict` reads it back.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Iterable

from mapf.config import (ConfigError, Setting, Values, boolean, build, check, check_fields, checked, choice, collect,
                         dataclass_schema, integer, items, list_of, number, section, text)
from storage.schema import FORMATS
from tokenizer import vocab

__all__ = ["ConfigError", "FitConfig", "ModelConfig", "SCHEMA", "build_config", "load_settings"]

POSITIVE = integer(minimum=1)
HEAD_NORMS = ("token", "sequence")  # training.blocks.HeadNorm
EMPTY_SLOTS = ("masked", "learned")  # an empty neighbour slot carries zeros, or the learned m^0
INITS = ("fan_in", "gpt2")
DECAYS = ("matrices", "all_2d")


@dataclass(frozen=True)
class ModelConfig:
    """Shape of the LC-MAPF network (docs/design.md, the model). Defaults: the paper's 3.24 M model."""

    # The observation the network reads: the tokenizer's format by default.
    vocab_size: int = checked(vocab.VOCAB_SIZE, POSITIVE)
    num_tokens: int = checked(vocab.NUM_TOKENS, POSITIVE)  # observation length
    num_slots: int = checked(vocab.NUM_SLOTS, POSITIVE)  # agent slots in the observation = adjacency width
    pad_token: int = checked(vocab.PAD, integer(minimum=0))
    width: int = checked(192, POSITIVE)  # encoder residual stream
    heads: int = checked(3, POSITIVE)  # every attention layer: 3 heads of 64 (inner width 192)
    head_dim: int = checked(64, POSITIVE)
    encoder_layers: int = checked(3, POSITIVE)
    latent_tokens: int = checked(32, POSITIVE)
    latent_width: int = checked(96, POSITIVE)  # latents, messages, decoder stream
    decoder_layers: int = checked(3, POSITIVE)
    # The paper's R: decoder passes; the first hears the learnable m^0, so R - 1 of them hear
    # computed messages (checkpoints of model version 1 counted exchanges: training.versions).
    rounds: int = checked(4, POSITIVE)
    mlp_ratio: int = checked(4, POSITIVE)
    lambda_init: float = checked(-4.0, number())  # differential attention: softplus(-4) ~ 0.018 at start
    # Where the LC-MAPF authors' code differs from the paper's text (docs/training.md, the options
    # table): the text's choice is the default, theirs the other value.
    head_norm: str = checked("token", choice(HEAD_NORMS, what="head norm"))  # sequence: theirs
    empty_slot: str = checked("masked", choice(EMPTY_SLOTS, what="empty slot"))  # learned: theirs
    init: str = checked("fan_in", choice(INITS, what="init"))  # gpt2: theirs
    future_heads: int = checked(0, integer(minimum=0))  # action heads for a_{t+1}, ...: len(loss.future_actions) - 1

    def __post_init__(self) -> None:
        check_fields(self, "model.")
        if not self.pad_token < self.vocab_size:
            raise ConfigError(f"model.pad_token {self.pad_token} is outside the vocabulary of {self.vocab_size}")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "ModelConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f"model: unknown key(s) {', '.join(unknown)}")
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


PRECISIONS = ("auto", "32-true", "32", "bf16-mixed", "bf16-true", "16-mixed")  # auto: training/precision.py
ACCELERATORS = ("auto", "cpu", "gpu", "cuda", "mps", "tpu")


def _run_name(value: Any) -> str:
    name = text()(value)
    if "/" in name:
        raise ValueError(f"a run name cannot contain '/', got {value!r}")
    return name


def _dataset_paths(value: Any) -> str | list[str]:
    """`data.path`: one folder, or several (a YAML list, or comma-separated) read as one stream."""
    paths = items(value)
    if not paths or not all(isinstance(p, str) and p for p in paths):
        raise ValueError(f"expected a dataset folder or a list of them, got {value!r}")
    return paths[0] if len(paths) == 1 else paths


def _betas(value: Any) -> list[float]:
    betas = list_of(number(0.0, 1.0, high_open=True))(value)
    if len(betas) != 2:
        raise ValueError(f"expected two numbers in [0, 1), got {value!r}")
    return list(betas)


def _devices(value: Any) -> int | str | list[int]:
    """Lightning's `devices`: a count, "auto", or a list of device indices."""
    if value == "auto":
        return value
    if isinstance(value, list):
        return list(list_of(integer(minimum=0))(value))
    return integer(minimum=1)(value)


def _strategy(value: Any) -> str:
    from lightning.pytorch.strategies import StrategyRegistry  # only when a strategy is named

    return choice(("auto", *StrategyRegistry.available_strategies()), what="strategy")(value)


def _map_type(value: Any) -> str:
    import mapf

    return choice(mapf.MAP_GENERATORS, what="map type")(value)


@dataclass(frozen=True)
class LossConfig:
    every_round: bool = checked(False, boolean())  # also supervise the logits after every round
    # Cross-entropy weights of the expert's a_t, a_{t+1}, ... (one action head each; the authors'
    # code: [4, 2, 1]); labels past a plan's end are ignored. Future labels need schema-v2 shards.
    future_actions: list[float] = checked([1.0], list_of(number(0.0, low_open=True)))


@dataclass(frozen=True)
class OptimConfig:
    lr: float = checked(6.0e-4, number(0.0, low_open=True))
    min_lr: float = checked(6.0e-5, number(0.0, low_open=True))
    warmup_steps: int = checked(8000, integer(minimum=0))  # optimizer steps
    decay_steps: int | None = checked(None, integer(minimum=1, optional=True))  # of the cosine; None: trainer.max_steps
    betas: list[float] = checked([0.9, 0.95], _betas)
    weight_decay: float = checked(0.1, number(0.0))
    # matrices: weight decay on matrices, embeddings and learned query tables only; all_2d: also
    # on the differential-attention lambdas and m^0 (the authors' code, where those are 2-D)
    decay: str = checked("matrices", choice(DECAYS, what="decay"))


@dataclass(frozen=True)
class DataConfig:
    path: str | list[str] = checked("data/default", _dataset_paths)
    format: str = checked("zarr", choice(FORMATS, what="format"))
    batch_size: int = checked(32, POSITIVE)  # samples (timesteps with all their agents) per micro-batch
    num_workers: int = checked(2, integer(minimum=0))
    shuffle_buffer: int = checked(4096, POSITIVE)


@dataclass(frozen=True)
class TrainerConfig:
    max_steps: int = checked(800_000, POSITIVE)  # optimizer steps
    accumulate_grad_batches: int = checked(16, POSITIVE)
    precision: str = checked("auto", choice(PRECISIONS, what="precision"))
    accelerator: str = checked("auto", choice(ACCELERATORS, what="accelerator"))
    devices: int | str | list[int] = checked(1, _devices)
    strategy: str = checked("auto", _strategy)
    num_nodes: int = checked(1, POSITIVE)
    gradient_clip_val: float | None = checked(1.0, number(0.0, optional=True))
    log_every_n_steps: int = checked(50, POSITIVE)
    compile: bool = checked(False, boolean())  # torch.compile the network (docs/benchmarks/train.md)
    threads: int | None = checked(None, integer(minimum=1, optional=True))  # torch threads on CPU; None: torch's


@dataclass(frozen=True)
class ValidationConfig:
    every_n_steps: int = checked(2000, integer(minimum=0))  # optimizer steps; 0 = never
    batches: int = checked(50, POSITIVE)  # micro-batches per validation


@dataclass(frozen=True)
class CheckpointConfig:
    every_n_steps: int = checked(5000, integer(minimum=0))  # periodic, kept (last.ckpt follows them)
    # last.ckpt alone, overwritten: what `--resume auto` continues after a kill -9 or a lost
    # machine (a SIGTERM or Ctrl-C saves at once anyway); 0 = only with the periodic ones.
    last_every_n_steps: int = checked(500, integer(minimum=0))


@dataclass(frozen=True)
class ClosedLoopConfig:
    """The periodic closed-loop check on evaluation.held_out instances."""

    every_n_steps: int = checked(0, integer(minimum=0))  # 0 = off
    instances: int = checked(8, POSITIVE)
    map_type: str = checked("random", _map_type)
    agents: int = checked(16, POSITIVE)
    seed: int = checked(12345, integer(minimum=0))
    sample: bool = checked(False, boolean())  # agents sample (argmax repeats deadlocks for ever)


@dataclass(frozen=True)
class FitConfig:
    """Every setting of `training fit`, checked (`load_settings`); `to_dict()` is the plain
    nested form that checkpoints, hparams.yaml and run identities store."""

    name: str = checked("lcmapf", _run_name)
    seed: int = checked(0, integer(minimum=0))
    run_dir: str = checked("runs", text())
    # Fine-tuning: start a new run from the weights of this checkpoint (same model config); the
    # optimizer, learning-rate schedule and data stream start afresh. Ignored when resuming.
    init_from: str | None = checked(None, text(optional=True))
    model: ModelConfig = section(ModelConfig)
    loss: LossConfig = section(LossConfig)
    optim: OptimConfig = section(OptimConfig)
    data: DataConfig = section(DataConfig)
    trainer: TrainerConfig = section(TrainerConfig)
    validation: ValidationConfig = section(ValidationConfig)
    checkpoint: CheckpointConfig = section(CheckpointConfig)
    closed_loop: ClosedLoopConfig = section(ClosedLoopConfig)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "FitConfig":
        """The settings of a nested dict (a `to_dict()`, a checkpoint's), checked as a file's."""
        return load_settings(None, mapping=values)


# Every key a training config may have, its default and its check.
SCHEMA: dict[str, Setting] = dataclass_schema(FitConfig)

# The flags of `training fit` that set a key (flags win over --set and the file).
FLAGS = {"data": "data.path", "run_dir": "run_dir", "max_steps": "trainer.max_steps", "init_from": "init_from"}


def _check_together(values: Values) -> None:
    if values["optim.decay_steps"] is None:
        values.replace("optim.decay_steps", values["trainer.max_steps"], values.origin("trainer.max_steps"))
    if values["optim.min_lr"] > values["optim.lr"]:
        raise values.error("optim.min_lr", f"must not exceed optim.lr ({values['optim.lr']:g}), "
                                           f"got {values['optim.min_lr']:g}")
    values.replace("loss.future_actions", list(values["loss.future_actions"]))  # a list, as checkpoints store it
    heads = len(values["loss.future_actions"]) - 1
    if values.given.get("model.future_heads") and values["model.future_heads"] != heads:
        raise values.error("model.future_heads", f"is {values['model.future_heads']} but loss.future_actions "
                                                 f"has {heads + 1} weights (it sets the heads: leave it out)")
    values.replace("model.future_heads", heads, values.origin("loss.future_actions"))


def load_settings(path: str | Path | None, overrides: Iterable[str] = (), flags: dict[str, Any] | None = None,
                  mapping: dict[str, Any] | None = None) -> FitConfig:
    """The checked settings of `training fit`: defaults <- YAML file (or a nested `mapping`) <-
    `--set` <- flags (`{flag name: value}` of FLAGS, None = not given)."""
    given = {key: (f"--{flag.replace('_', '-')}", (flags or {}).get(flag)) for flag, key in FLAGS.items()}
    values = check(SCHEMA, collect(SCHEMA, path=path, overrides=overrides, flags=given, mapping=mapping,
                                   kind="train"))
    _check_together(values)
    try:
        return build(FitConfig, values)
    except ConfigError as error:  # the model's own cross-field check (pad_token in the vocabulary)
        raise values.error("model.pad_token", str(error)) from None


def build_config(user: dict[str, Any] | None = None, overrides: Iterable[str] = ()) -> FitConfig:
    """The defaults <- a nested dict of settings <- `key=value` overrides, checked (for code and tests)."""
    return load_settings(None, overrides, mapping=user or {})
