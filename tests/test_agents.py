import re
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from lambert_tutorial.agents import (MODEL_NAMES, MODELS, CnnGruAgent, LambertAgent, color_of, count_parameters, label_of,
                                     make_agent)
from lambert_tutorial.config import ModelConfig

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.parametrize("name", list(MODELS))
def test_output_shapes(name, tokenizer, real_observations):
    images, missions = real_observations
    tokens = tokenizer.encode(images[:5], missions[:5])
    agent = make_agent(ModelConfig(name=name), tokenizer)
    out = agent(tokens, need_mlm=True, need_weights=True)
    assert out.logits.shape == (5, 7) and out.value.shape == (5,)
    if name == "cnn-gru":
        assert out.mlm_logits is None and out.attentions is None
    else:
        assert out.mlm_logits.shape == (5, tokenizer.seq_len, tokenizer.vocab_size)
        assert [a.shape for a in out.attentions] == [(5, 4, tokenizer.seq_len, tokenizer.seq_len)] * 3
        plain = agent(tokens)  # the rollout path: no MLM logits, no weights, same policy
        assert plain.mlm_logits is None and plain.attentions is None
        torch.testing.assert_close(plain.logits, out.logits)


def test_lambert_and_noml_are_the_same_network(tokenizer):
    a = make_agent(ModelConfig(name="lambert"), tokenizer)
    b = make_agent(ModelConfig(name="lambert-noml"), tokenizer)
    assert type(a) is type(b) is LambertAgent
    assert [(n, p.shape) for n, p in a.named_parameters()] == [(n, p.shape) for n, p in b.named_parameters()]
    assert isinstance(make_agent(ModelConfig(name="cnn-gru"), tokenizer), CnnGruAgent)


def test_the_registry_holds_the_papers_three_models_each_with_its_network_variant_label_and_colour():
    assert MODEL_NAMES == ("lambert", "lambert-noml", "cnn-gru")  # the paper's order (Fig. 3), as every table shows it
    assert MODELS["lambert"].network is MODELS["lambert-noml"].network is LambertAgent  # one network ...
    assert MODELS["lambert"].variant.mask_loss and not MODELS["lambert-noml"].variant.mask_loss  # ... two losses
    assert MODELS["cnn-gru"].network is CnnGruAgent and not MODELS["cnn-gru"].variant.masked_inputs
    assert [m for m in MODEL_NAMES if MODELS[m].has_attention] == ["lambert", "lambert-noml"]
    assert len({m.label for m in MODELS.values()}) == len({m.color for m in MODELS.values()}) == 3
    assert label_of("lambert") == "lamBERT (prop.)" and label_of("other") == "other" and color_of("other") is None


def test_unknown_model_is_named(tokenizer):
    with pytest.raises(ValueError, match="unknown model 'bert'; choose from lambert, lambert-noml, cnn-gru"):
        make_agent(ModelConfig(name="bert"), tokenizer)


@pytest.mark.parametrize("name", ["lambert", "cnn-gru"])
def test_policy_depends_on_the_mission(name, tokenizer, real_observations):
    """Toy objective: the action to take is the index of the mission's color, whatever the image."""
    torch.manual_seed(0)
    images, missions = real_observations
    images, missions = images[::500], missions[::500]  # 24 real observations from the three tasks
    colors = ["red", "green", "blue", "purple", "yellow", "grey"]
    targets = torch.tensor([colors.index(m.split()[-2]) for m in missions])
    tokens = tokenizer.encode(images, missions)
    agent = make_agent(ModelConfig(name=name), tokenizer)
    optimizer = torch.optim.Adam(agent.parameters(), lr=1e-3)
    for _ in range(200):
        logits = agent(tokens).logits
        if (logits.argmax(1) == targets).all():
            break
        optimizer.zero_grad()
        F.cross_entropy(logits, targets).backward()
        optimizer.step()
    assert (logits.argmax(1) == targets).all()
    # one image, two missions: two different actions
    pair = tokenizer.encode(images[:1].repeat(2, axis=0), ["go to the red key", "go to the blue key"])
    assert agent(pair).logits.argmax(1).tolist() == [0, 2]


def test_readme_states_the_parameter_counts(tokenizer):
    text = README.read_text()
    for name in MODELS:
        count = count_parameters(make_agent(ModelConfig(name=name), tokenizer))
        row = re.search(rf"^\| `{re.escape(name)}` \| ([\d,]+) \|", text, re.M)
        assert row, f"README has no parameter row for {name}"
        assert int(row.group(1).replace(",", "")) == count, f"README count for {name} is stale: {count:,}"


def test_cnn_gru_on_a_batch_equals_it_on_each_sample_alone(tokenizer, real_observations):
    """The batch reads each distinct mission once; outputs and gradients are those of one sample at a time."""
    torch.manual_seed(0)
    images, missions = real_observations
    tokens = tokenizer.encode(images[::400], missions[::400])  # 30 observations, missions repeat
    assert len(set(missions[::400])) < len(tokens)
    agent = make_agent(ModelConfig(name="cnn-gru"), tokenizer)
    loss = lambda out: out.logits.pow(2).sum() + out.value.sum()
    batch = agent(tokens)
    batch_grads = torch.autograd.grad(loss(batch), list(agent.parameters()))
    alone = [agent(tokens[i:i + 1]) for i in range(len(tokens))]
    torch.testing.assert_close(batch.logits, torch.cat([out.logits for out in alone]))
    torch.testing.assert_close(batch.value, torch.cat([out.value for out in alone]))
    alone_grads = torch.autograd.grad(sum(loss(out) for out in alone), list(agent.parameters()))
    for (name, _), fast, ref in zip(agent.named_parameters(), batch_grads, alone_grads):
        torch.testing.assert_close(fast, ref, msg=lambda m: f"{name}: {m}")
