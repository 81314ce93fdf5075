"""Run health: does the network still respond to what it sees and is told, and how far the masking moves PPO's ratio.

A network has collapsed when it gives the same pi(.|o) and V(o) for every observation: its return then says only
that it stopped learning, not why. These measures are cheap enough for every update and are read off the update's
own rollout, with no random draw of their own, so a resumed run logs the same values and stays bit-identical:

- `repr_spread`: the std over probe observations of the vector the actor-critic heads read ([CLS] of the last
  layer for the BERT models, the CNN and GRU features for CNN+GRU), averaged over its features.
- `pi_spread`: the mean total variation between pi(.|o) and the probe set's mean policy; `value_spread`: the std of
  V(o). Both near 0 is a collapse (`is_collapsed`).
- `mission_tv`: the mean total variation between pi(.|o, true mission) and pi(.|o, another mission of the same
  env): how much the policy depends on its instruction.
- `max_sublayer_norm`: the largest mean norm of a sublayer's output (attention or feed-forward, before the
  residual sum); BERT models only. Post-LN blocks whose sublayers outgrow the residual stream map every input to
  nearly the same vector.
- `kl_floor`, `clip_frac_floor`: PPO's approx_kl and clip fraction before any gradient step, theta = theta_old,
  on the update's masked copies against pi_old on the unmasked o_t: the part of the logged ratio statistics that
  comes from the masking alone (0 for CNN+GRU, which is never masked).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from lambert_tutorial.agents import cls_only
from lambert_tutorial.tokenizer import Tokenizer

HEALTH_COLUMNS = ("repr_spread", "pi_spread", "value_spread", "mission_tv", "max_sublayer_norm", "kl_floor",
                  "clip_frac_floor")
PROBE_TIMES = 8  # rollout steps whose observations (all N envs at each) form the probe set
FLOOR_SAMPLES = 1024  # update samples the ratio floor is measured on (evenly strided)
# pi_spread and value_spread both below this: the same output for every observation. The collapsed first-sweep w/o ML
# run moved pi by at most 7e-7 and V by ~1e-6; a fresh lamBERT has pi_spread ~5e-5 (near uniform) but V spread ~1e-2.
COLLAPSE_TOLERANCE = 1e-4


def probe_ids(input_ids: torch.Tensor, language_start: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Probe observations from a rollout's tokens (T, N, L): all envs at PROBE_TIMES evenly spaced steps, and the
    same observations told the mission that the same env had half a rollout later (the same task, mostly another
    mission). -> (ids (P, L), counterfactual ids (P, L))."""
    steps = input_ids.shape[0]
    times = torch.linspace(0, steps - 1, min(PROBE_TIMES, steps)).long()
    later = (times + steps // 2) % steps
    ids = input_ids[times].flatten(0, 1)
    told = ids.clone()
    told[:, language_start:] = input_ids[later].flatten(0, 1)[:, language_start:]
    return ids, told


def total_variation(p: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """0.5 * sum |p - q| over the last dimension."""
    return 0.5 * (p - q).abs().sum(-1)


def sublayer_outputs(agent: nn.Module) -> tuple[list[torch.Tensor], Callable[[], None]]:
    """Forward hooks on every attention and feed-forward sublayer of a BERT agent: (outputs seen, remove)."""
    seen: list[torch.Tensor] = []
    handles = []
    for layer in getattr(getattr(agent, "encoder", None), "layers", []):
        handles.append(layer.attention.register_forward_hook(lambda m, i, out: seen.append(out[0])))
        handles.append(layer.ffn.register_forward_hook(lambda m, i, out: seen.append(out)))
    return seen, lambda: [h.remove() for h in handles]


@torch.no_grad()
def representation_health(agent: nn.Module, tokenizer: Tokenizer, input_ids: torch.Tensor) -> dict[str, float]:
    """repr_spread, pi_spread, value_spread, mission_tv and max_sublayer_norm on a rollout's tokens (T, N, L);
    mission_tv is left out where no probe observation was told another mission, max_sublayer_norm for CNN+GRU."""
    device = next(agent.parameters()).device
    ids, told = (t.to(device) for t in probe_ids(input_ids, tokenizer.language_start))
    seen, remove = sublayer_outputs(agent)
    try:
        out = agent(tokenizer.from_ids(ids))  # every row of every layer, so that the sublayer norms see all tokens
    finally:
        remove()
    pi = out.logits.float().softmax(-1)
    differs = (told != ids).any(1)  # an env still in the same episode, or told the same mission, tells nothing
    mission_tv = torch.empty(0)
    if differs.any():
        told_tokens = tokenizer.from_ids(told[differs])
        told_pi = agent(told_tokens, read_out=cls_only(told_tokens)).logits.float().softmax(-1)
        mission_tv = total_variation(pi[differs], told_pi)
    health = {
        "repr_spread": out.features.float().std(0).mean().item(),
        "pi_spread": total_variation(pi, pi.mean(0, keepdim=True)).mean().item(),
        "value_spread": out.value.float().std().item(),
    }
    if len(mission_tv):  # left out (an empty cell of the log) where it cannot be measured
        health["mission_tv"] = mission_tv.mean().item()
    if seen:
        health["max_sublayer_norm"] = max(s.float().norm(dim=-1).mean().item() for s in seen)
    return health


@torch.no_grad()
def ratio_floor(agent: nn.Module, tokenizer: Tokenizer, samples: dict[str, torch.Tensor],
                clip_eps: float) -> dict[str, float]:
    """kl_floor and clip_frac_floor: approx_kl and the clip fraction at theta = theta_old, on FLOOR_SAMPLES of the
    update's samples (masked copies for the BERT models) against their log pi_old."""
    n = len(samples["actions"])
    rows = torch.arange(0, n, max(1, n // FLOOR_SAMPLES), device=samples["actions"].device)
    tokens = tokenizer.from_ids(samples["input_ids"][rows])
    logits = agent(tokens, read_out=cls_only(tokens)).logits.float()
    log_ratio = torch.distributions.Categorical(logits=logits).log_prob(samples["actions"][rows])
    log_ratio = log_ratio - samples["old_log_probs"][rows]
    ratio = log_ratio.exp()
    return {"kl_floor": ((ratio - 1) - log_ratio).mean().item(),
            "clip_frac_floor": ((ratio - 1).abs() > clip_eps).float().mean().item()}


def is_collapsed(row: dict) -> bool:
    """The same pi and V for every probe observation (a log row, or per_mission.json's health)."""
    return row["pi_spread"] < COLLAPSE_TOLERANCE and row["value_spread"] < COLLAPSE_TOLERANCE
