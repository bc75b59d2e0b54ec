"""The paper's R and the authors' options (docs/training.md, the options table): each option
against a slow formulation written from its definition, and the shipped policy unchanged."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from training.blocks import EPS, HeadNorm
from training.config import ModelConfig, build_config
from training.model import LCMAPF
from training.module import AUTHORS_2D, future_action_loss, parameter_groups
from training.policy import model_from_checkpoint
from training.support import checkpoint_file
from training.versions import CHECKPOINT_KEY, MODEL_VERSION, read_checkpoint, upgrade_metadata
from training_synthetic import PAD, random_batch, tiny_model, tiny_model_config

GOLDEN = Path(__file__).parent / "data" / "pretrained_logits.npz"


def test_the_shipped_policy_computes_the_same_logits_to_the_bit():
    """Its checkpoint is model version 1 (rounds: 2 exchanges); read as version 2 it has rounds 3
    (decoder passes) and every round's logits equal those the code gave before the change
    (tests/training/data/pretrained_logits.npz, written by that code on fixed inputs)."""
    golden = np.load(GOLDEN)
    model = model_from_checkpoint(checkpoint_file("pretrained")).eval()
    assert model.config.rounds == 3
    with torch.no_grad():
        logits = model.round_logits(torch.from_numpy(golden["obs"].astype(np.int64)),
                                    torch.from_numpy(golden["adj"].astype(np.int64)))
    assert logits.shape == golden["logits"].shape
    np.testing.assert_array_equal(logits.numpy(), golden["logits"])


def test_version_1_metadata_reads_as_the_same_network():
    saved = {"config": {"model": tiny_model_config().to_dict()}}
    for key in ("head_norm", "empty_slot", "init", "future_heads"):
        del saved["config"]["model"][key]
    saved["config"]["model"]["rounds"] = 2
    upgrade_metadata(saved)
    model = saved["config"]["model"]
    assert model["rounds"] == 3 and saved["model_version"] == MODEL_VERSION
    assert (model["head_norm"], model["empty_slot"], model["init"], model["future_heads"]) == ("token", "masked",
                                                                                                "fan_in", 0)
    again = copy.deepcopy(saved)
    upgrade_metadata(again)  # a version-2 checkpoint is left as it is
    assert again == saved


def test_new_checkpoints_record_the_model_version(tmp_path):
    from training.policy import Policy

    path = tmp_path / "weights.ckpt"
    Policy(tiny_model()).save(path)
    checkpoint = torch.load(path, weights_only=True)
    assert checkpoint[CHECKPOINT_KEY]["model_version"] == MODEL_VERSION
    assert read_checkpoint(path)[CHECKPOINT_KEY]["config"]["model"]["rounds"] == 3  # not upgraded again


def test_rounds_are_decoder_passes():
    model, batch = tiny_model(), random_batch(1, [4, 3])
    calls = []
    handle = model.decoder.register_forward_hook(lambda *_: calls.append(1))
    with torch.no_grad():
        per_round = model.round_logits(batch["obs"], batch["adj"], rounds=4)
    handle.remove()
    assert len(calls) == 4 and per_round.shape[0] == 4
    with pytest.raises(ValueError, match="rounds must be >= 1"):
        model(batch["obs"], batch["adj"], rounds=0)


def test_paper_configuration_counts():
    model = LCMAPF(ModelConfig())
    assert model.config.rounds == 4
    assert model.num_parameters() == 3_240_440
    # the authors' three heads add two 96 x 5 maps
    assert LCMAPF(ModelConfig(future_heads=2)).num_parameters() == 3_240_440 + 2 * 96 * 5


def slow_sequence_norm(y: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """GroupNorm's definition, loop by loop: per row b and head h, the mean and (biased) variance
    of y[b, :, h, :] over every token and channel, then the per-channel affine map."""
    out = torch.empty_like(y)
    rows, _, heads, head_dim = y.shape
    for b in range(rows):
        for h in range(heads):
            group = y[b, :, h, :]
            mean = group.mean()
            variance = ((group - mean) ** 2).mean()
            channels = slice(h * head_dim, (h + 1) * head_dim)
            out[b, :, h, :] = (group - mean) / torch.sqrt(variance + EPS) * weight[channels] + bias[channels]
    return out


def test_sequence_head_norm_is_group_norm_over_the_sequence():
    torch.manual_seed(3)
    norm = HeadNorm(3, 4, "sequence")
    with torch.no_grad():
        norm.weight.normal_()
        norm.bias.normal_()
    y = torch.randn(5, 7, 3, 4, dtype=torch.float64)
    expected = slow_sequence_norm(y, norm.weight.double(), norm.bias.double())
    torch.testing.assert_close(norm.double()(y), expected)


def test_token_head_norm_is_group_norm_of_each_token():
    torch.manual_seed(4)
    norm = HeadNorm(3, 4, "token")
    y = torch.randn(5, 7, 3, 4)
    for t in range(7):  # each token alone is a sequence of one
        torch.testing.assert_close(norm(y)[:, t:t + 1], slow_sequence_norm(y[:, t:t + 1], norm.weight, norm.bias))


def pad_embedding_sensitivity(model: LCMAPF, batch: dict[str, torch.Tensor]) -> float:
    """How far the logits move when the `!` token's embedding changes."""
    with torch.no_grad():
        before = model(batch["obs"], batch["adj"])
        model.encoder.token_embedding.weight[PAD] += 3.0
        after = model(batch["obs"], batch["adj"])
        model.encoder.token_embedding.weight[PAD] -= 3.0
    return float((after - before).abs().max())


def test_sequence_head_norm_lets_pads_into_the_statistics():
    """Per token (the paper's text), pad tokens never reach an agent's logits; over the sequence
    (the authors' GroupNorm on [B, C, T]) they do."""
    batch = random_batch(5, [6])
    assert pad_embedding_sensitivity(tiny_model(head_norm="token"), batch) < 1e-5
    assert pad_embedding_sensitivity(tiny_model(head_norm="sequence"), batch) > 1e-3


def heard_per_round(model: LCMAPF, batch: dict[str, torch.Tensor]) -> list[torch.Tensor]:
    heard = []
    handle = model.decoder.register_forward_pre_hook(lambda _m, args: heard.append(args[1].clone()))
    with torch.no_grad():
        model(batch["obs"], batch["adj"], rounds=3)
    handle.remove()
    return heard


@pytest.mark.parametrize("empty_slot", ["masked", "learned"])
def test_empty_slots_carry_zeros_or_the_learned_initial_message(empty_slot: str):
    model, batch = tiny_model(empty_slot=empty_slot), random_batch(6, [5, 7])
    empty = batch["adj"] < 0
    assert empty.any()
    heard = heard_per_round(model, batch)
    m0 = model.initial_message.detach()
    assert torch.equal(heard[0], m0.expand_as(heard[0]))  # round 1: m^0 in every slot
    for later in heard[1:]:
        expected = m0 if empty_slot == "learned" else torch.zeros_like(m0)
        assert torch.equal(later[empty], expected.expand(int(empty.sum()), -1))


def test_the_empty_slot_only_shows_through_a_sequence_head_norm():
    batch = random_batch(7, [5, 7])

    def logits(**options) -> torch.Tensor:
        with torch.no_grad():
            return tiny_model(seed=1, **options)(batch["obs"], batch["adj"])

    torch.testing.assert_close(logits(empty_slot="learned"), logits(empty_slot="masked"))
    differs = logits(empty_slot="learned", head_norm="sequence") - logits(empty_slot="masked", head_norm="sequence")
    assert differs.abs().max() > 1e-4


def test_gpt2_init_follows_the_authors_scales():
    torch.manual_seed(0)
    model = LCMAPF(ModelConfig(init="gpt2"))
    c = model.config

    def std(tensor: torch.Tensor) -> float:
        return float(tensor.detach().float().std())

    assert std(model.encoder.blocks[0].attn.qkv.weight) == pytest.approx(0.02, rel=0.02)
    assert std(model.encoder.token_embedding.weight) == pytest.approx(0.02, rel=0.05)
    assert std(model.encoder.latents) == pytest.approx(0.02, rel=0.1)
    assert std(model.encoder.blocks[1].attn.out.weight) == pytest.approx(0.02 / np.sqrt(2 * c.encoder_layers),
                                                                         rel=0.03)
    assert std(model.encoder.latent_block.mlp.down.weight) == pytest.approx(0.02 / np.sqrt(2 * c.encoder_layers),
                                                                            rel=0.03)
    assert std(model.decoder.readout.attn.out.weight) == pytest.approx(0.02 / np.sqrt(2 * c.decoder_layers),
                                                                       rel=0.05)
    assert std(model.message_head.weight) == pytest.approx(0.02, rel=0.05)
    # outside the two stacks: PyTorch's defaults
    assert std(model.decoder.slot_embedding.weight) == pytest.approx(1.0, rel=0.1)
    assert std(model.initial_message) == pytest.approx(1.0, rel=0.25)
    bound = c.latent_width**-0.5  # kaiming-uniform(a=sqrt(5)) of nn.Linear
    assert float(model.action_head.weight.detach().abs().max()) <= bound
    assert std(model.action_head.weight) == pytest.approx(bound / np.sqrt(3), rel=0.15)
    # norms untouched
    assert torch.equal(model.encoder.blocks[0].attn.head_norm.weight, torch.ones(c.heads * c.head_dim))
    assert torch.equal(model.encoder.blocks[0].attn.lambdas, torch.full((c.heads,), c.lambda_init))


def test_fan_in_init_is_unchanged_by_the_option():
    """The default init draws the same weights as before the options existed (the seed's stream)."""
    torch.manual_seed(0)
    model = LCMAPF(tiny_model_config())
    torch.manual_seed(0)
    reference = LCMAPF(tiny_model_config(init="fan_in"))
    for (name, a), (_, b) in zip(model.state_dict().items(), reference.state_dict().items()):
        assert torch.equal(a, b), name
    assert float(model.encoder.blocks[0].attn.qkv.weight.std()) == pytest.approx(32**-0.5, rel=0.05)


@pytest.mark.parametrize("decay", ["matrices", "all_2d"])
def test_weight_decay_groups(decay: str):
    model = tiny_model()
    decayed, undecayed = parameter_groups(model, 0.1, decay)
    decayed_ids = {id(p) for p in decayed["params"]}
    for name, parameter in model.named_parameters():
        authors_2d = name.rsplit(".", 1)[-1] in AUTHORS_2D
        norm = "norm" in name  # RMSNorm gains, QK-norm gains, the head norm's weight and bias
        expected = parameter.ndim >= 2 or (decay == "all_2d" and authors_2d)
        assert (id(parameter) in decayed_ids) == expected, name
        if norm:
            assert id(parameter) not in decayed_ids, name
    assert decayed["weight_decay"] == 0.1 and undecayed["weight_decay"] == 0.0
    assert len(decayed["params"]) + len(undecayed["params"]) == len(list(model.parameters()))


def test_future_action_loss_ignores_unknown_labels():
    torch.manual_seed(0)
    logits = [torch.randn(6, 5), torch.randn(6, 5)]
    labels = torch.tensor([[1, 2], [0, -1], [4, -1], [-1, -1], [3, 0], [2, -1]])
    losses, known = future_action_loss(logits, labels)
    for head in range(2):
        rows = labels[:, head] >= 0
        torch.testing.assert_close(losses[head], F.cross_entropy(logits[head][rows], labels[rows, head]))
    assert known.tolist() == [1.0, 1.0]
    losses, known = future_action_loss([torch.randn(2, 5)], torch.full((2, 1), -1))
    assert losses.item() == 0.0 and known.item() == 0.0


def test_the_multi_action_loss_is_the_authors_weighted_mean():
    """(4 CE_t + 2 CE_t+1 + 1 CE_t+2) / 7 with every label known; a batch without future labels
    (relabelled data) keeps its a_t cross-entropy unscaled."""
    from training.module import LCMAPFModule

    model = {k: v for k, v in tiny_model_config().to_dict().items() if k != "future_heads"}
    config = build_config({"model": model}, ["loss.future_actions=[4,2,1]"])
    torch.manual_seed(0)
    module = LCMAPFModule(config.model, config.optim, config.loss)
    batch = random_batch(8, [5, 4])
    rows = batch["obs"].shape[0]
    batch["action"] = torch.randint(0, 5, (rows,))
    batch["future_action"] = torch.randint(0, 5, (rows, 2), dtype=torch.int8)
    with torch.no_grad():
        loss, logits = module._loss(batch)
        per_round, features = module.model.communicate(module.model.encoder(batch["obs"].long()), batch["adj"])
        heads = [per_round[-1], *module.model.future_logits(features)]
        labels = [batch["action"], *batch["future_action"].long().unbind(1)]
        expected = sum(w * F.cross_entropy(h, y) for w, h, y in zip((4, 2, 1), heads, labels)) / 7
        torch.testing.assert_close(loss, expected)
        batch["future_action"].fill_(-1)
        unlabelled, _ = module._loss(batch)
        torch.testing.assert_close(unlabelled, F.cross_entropy(per_round[-1], batch["action"]))


def test_future_actions_set_the_heads():
    config = build_config({}, ["loss.future_actions=[4,2,1]"])
    assert config.model.future_heads == 2 and config.loss.future_actions == [4.0, 2.0, 1.0]
    assert build_config({}).model.future_heads == 0
    from mapf.config import ConfigError

    with pytest.raises(ConfigError, match="model.future_heads.*loss.future_actions"):
        build_config({}, ["loss.future_actions=[4,2,1]", "model.future_heads=1"])
    with pytest.raises(ConfigError, match="head norm"):
        build_config({}, ["model.head_norm=tokens"])


def test_the_model_reads_the_tokenizers_format():
    """The network's defaults are the tokenizer's vocabulary, length, slots and pad; a tokenized
    observation fits it (a test that fails when either side changes alone)."""
    import mapf
    import tokenizer

    config = ModelConfig()
    assert (config.vocab_size, config.num_tokens, config.num_slots, config.pad_token) == (
        tokenizer.VOCAB_SIZE, tokenizer.NUM_TOKENS, tokenizer.NUM_SLOTS, tokenizer.PAD)
    grid = mapf.generate_map("random", 3, height=12, width=12)
    starts, goals = mapf.sample_instance(grid, 5, 3)
    tokens, adjacency = tokenizer.tokenize(grid, starts, goals, tokenizer.empty_history(5))
    assert tokens.shape == (5, config.num_tokens) and adjacency.shape == (5, config.num_slots)
    assert int(tokens.max()) < config.vocab_size and (tokens[:, -1] == config.pad_token).all()
    model = tiny_model()
    assert model.encoder.token_embedding.num_embeddings == tokenizer.VOCAB_SIZE
    assert model.encoder.slot_embedding.num_embeddings == tokenizer.NUM_SLOTS
    with torch.no_grad():
        logits = model(torch.from_numpy(tokens.astype(np.int64)), torch.from_numpy(adjacency.astype(np.int64)))
    assert logits.shape == (5, mapf.NUM_ACTIONS)
