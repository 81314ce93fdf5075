"""The kernel stages of `lambert-tutorial bench`: the matrix-unit roofline, lamBERT's update and inference."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

from lambert_tutorial.agents import MODELS, make_agent
from lambert_tutorial.config import ExperimentConfig
from lambert_tutorial.envs import N_ACTIONS, make_vector_env
from lambert_tutorial.ppo import PPOUpdate
from lambert_tutorial.rollout import RolloutCollector
from lambert_tutorial.runtime import seed_everything
from lambert_tutorial.tokenizer import TokenBatch, Tokenizer


def summary(values: list[float]) -> dict[str, float]:
    """Median, min and max of repeated measurements."""
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


def timed(fn: Callable[[], object], repeats: int, per_call: int) -> list[float]:
    """`per_call` items / seconds of each of `repeats` calls, after one warm-up call, CUDA synchronized around each.

    Ours rather than torch.utils.benchmark.Timer: its timeit() warms up twice before every measurement and its
    default is one thread, where these figures are each single call at this process's thread count."""
    sync = torch.cuda.synchronize if torch.cuda.is_available() else (lambda: None)
    fn()
    rates = []
    for _ in range(repeats):
        sync()
        start = time.perf_counter()
        fn()
        sync()
        rates.append(per_call / (time.perf_counter() - start))
    return rates


class PlainTransformer(nn.Module):
    """The naive reference of the same size: nn.TransformerEncoder, every row of every layer, MLM head everywhere."""

    def __init__(self, cfg: ExperimentConfig, tokenizer: Tokenizer):
        super().__init__()
        bert = cfg.model.bert
        self.token = nn.Embedding(tokenizer.vocab_size, bert.d_model)
        self.position = nn.Embedding(tokenizer.seq_len, bert.d_model)
        layer = nn.TransformerEncoderLayer(bert.d_model, bert.n_heads, bert.d_ff, dropout=0.0, activation="gelu",
                                           batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, bert.n_layers, enable_nested_tensor=False)
        self.policy_value = nn.Linear(bert.d_model, N_ACTIONS + 1)
        self.mlm = nn.Linear(bert.d_model, tokenizer.vocab_size)

    def loss(self, tokens: TokenBatch, labels: torch.Tensor) -> torch.Tensor:
        hidden = self.encoder(self.token(tokens.input_ids) + self.position(tokens.position_ids),
                              src_key_padding_mask=tokens.pad_mask)
        mlm_logits = self.mlm(hidden).flatten(0, 1)  # (B * L, vocab)
        return self.policy_value(hidden[:, 0]).square().mean() + F.cross_entropy(mlm_logits, labels.flatten())


def op_profile(fn: Callable[[], object], calls: int = 3, top: int = 8) -> list[dict]:
    """Where the time of `fn` goes: the `top` operators by own time, as shares of the total (torch.profiler)."""
    fn()
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
        for _ in range(calls):
            fn()
    ops = sorted(prof.key_averages(), key=lambda op: op.self_cpu_time_total, reverse=True)
    total = sum(op.self_cpu_time_total for op in ops)
    return [{"op": op.key, "share": op.self_cpu_time_total / total} for op in ops[:top]]


def bench_lambert_kernels(cfg: ExperimentConfig, repeats: int, device) -> dict[str, dict]:
    """(a) forward+backward+step samples/s at minibatch B (ours in fp32 and bf16, the plain reference);
    (b) inference samples/s at the rollout batch N, as the rollout calls it."""
    seed_everything(cfg.seed)
    tokenizer = Tokenizer()
    agent = make_agent(cfg.model, tokenizer).to(device)
    update = PPOUpdate(agent, tokenizer, MODELS["lambert"].variant, cfg.ppo, cfg.mask, torch.Generator().manual_seed(0))
    envs = make_vector_env(cfg.env_ids, cfg.rollout.n_envs, max_steps=cfg.envs.max_steps)
    collector = RolloutCollector(envs, tokenizer, agent, device)
    collector.reset(cfg.seed)
    rollout, _ = collector.collect(cfg.rollout.n_steps)  # real token sequences to time on
    collector.envs.close()
    samples = {k: v.to(device) for k, v in update.samples(rollout).items()}
    batch = {k: v[:cfg.ppo.minibatch_size] for k, v in samples.items()}

    def step(loss: torch.Tensor, optimizer: torch.optim.Optimizer) -> None:
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    def train_step(precision: str) -> Callable[[], None]:
        def run() -> None:
            update.precision = precision
            step(update.minibatch_loss(batch)[0], update.optimizer)
        return run

    plain = PlainTransformer(cfg, tokenizer).to(device)
    plain_optimizer = torch.optim.Adam(plain.parameters())
    plain_tokens = tokenizer.from_ids(batch["input_ids"])

    def infer():
        with torch.no_grad():
            collector.policy(collector.obs)  # the observations the rollout ended on

    b = cfg.ppo.minibatch_size
    update_rate = summary(timed(train_step("fp32"), repeats, b))
    return {
        "update_samples_per_s": update_rate,
        "shape_roofline": bench_shape_roofline(cfg, tokenizer.seq_len, b / update_rate["median"], repeats, device),
        "update_bf16_samples_per_s": summary(timed(train_step("bf16"), repeats, b)),
        "plain_transformer_samples_per_s": summary(timed(
            lambda: step(plain.loss(plain_tokens, batch["labels"]), plain_optimizer), repeats, b)),
        "inference_samples_per_s": summary(timed(infer, repeats * 4, cfg.rollout.n_envs)),
        "update_profile": op_profile(train_step("fp32")),
    }


def bench_matmul(device, repeats: int, n: int = 1024) -> dict[str, float]:
    """GFLOP/s of a square fp32 matrix product: what this machine's matrix units give at best (a roofline)."""
    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)

    def product():
        for _ in range(10):
            a @ b
        if device.type == "cuda":
            torch.cuda.synchronize()

    return summary([rate / 1e9 for rate in timed(product, repeats, 10 * 2 * n**3)])


def update_products(cfg: ExperimentConfig, seq_len: int) -> dict[str, tuple[tuple[int, ...], tuple[int, ...], int]]:
    """The matrix products of one minibatch's forward pass at its real shapes: name -> (a, b, times per pass).
    Layers before the last compute every row; the last computes keys and values for every row, the rest only for
    the few read-out rows, which are left out here (their share is ~1/L)."""
    bert, b = cfg.model.bert, cfg.ppo.minibatch_size
    rows, d, heads, layers = b * seq_len, bert.d_model, bert.n_heads, bert.n_layers
    return {
        "qkv projection": ((rows, d), (d, 3 * d), layers - 1),
        "key and value projection, last layer": ((rows, d), (d, 2 * d), 1),
        "attention output projection": ((rows, d), (d, d), layers - 1),
        "feed-forward in": ((rows, d), (d, bert.d_ff), layers - 1),
        "feed-forward out": ((rows, bert.d_ff), (bert.d_ff, d), layers - 1),
        "attention scores QK^T": ((b * heads, seq_len, d // heads), (b * heads, d // heads, seq_len), layers - 1),
        "attention context AV": ((b * heads, seq_len, seq_len), (b * heads, seq_len, d // heads), layers - 1),
    }


def bench_shape_roofline(cfg: ExperimentConfig, seq_len: int, step_s: float, repeats: int, device) -> dict:
    """Each of the update's matrix products timed alone at its real shape (GFLOP/s), and the time one minibatch step
    would take if it did nothing but these products at those rates: forward once, backward twice (the gradients of
    both operands), the usual 3x. `share` = that time / the measured step time `step_s`."""
    products, limit_s = {}, 0.0
    for name, (a_shape, b_shape, times) in update_products(cfg, seq_len).items():
        a, b = torch.randn(a_shape, device=device), torch.randn(b_shape, device=device)
        flops = 2 * a.shape[-2] * a.shape[-1] * b.shape[-1] * (a.shape[0] if a.dim() == 3 else 1)
        rate = statistics.median(timed(lambda: a @ b, repeats, flops))
        products[name] = {"a": list(a_shape), "b": list(b_shape), "times": times, "gflops": rate / 1e9}
        limit_s += 3 * times * flops / rate
    return {"products": products, "limit_s": limit_s, "step_s": step_s, "share": limit_s / step_s}


def kernel_lines(kernels: dict, row: Callable[[str, dict], str]) -> list[str]:
    """The table's lines of stage (a)-(b): the update and inference kernels."""
    lines = []
    lines.append(row("lamBERT update, samples/s (fwd+bwd+Adam)", kernels["update_samples_per_s"]))
    lines.append(row("  the same with bf16 autocast", kernels["update_bf16_samples_per_s"]))
    lines.append(row("  plain nn.TransformerEncoder, same size", kernels["plain_transformer_samples_per_s"]))
    ratio = kernels["update_samples_per_s"]["median"] / kernels["plain_transformer_samples_per_s"]["median"]
    lines.append(f"{'  ratio ours / plain (medians)':<48} {ratio:>9.2f}")
    lines.append(row("lamBERT inference, samples/s (rollout batch)", kernels["inference_samples_per_s"]))
    short = lambda op: op.removeprefix("aten::").replace("_scaled_dot_product_flash_attention_for_cpu", "attention")
    shares = ", ".join(f"{short(op['op'])} {op['share']:.0%}" for op in kernels["update_profile"][:5])
    lines.append(f"  update time by operator: {shares}")
    roof = kernels["shape_roofline"]
    rates = ", ".join(f"{name} {p['gflops']:.0f}" for name, p in roof["products"].items())
    lines.append(f"  its matrix products alone at their shapes, GFLOP/s: {rates}")
    lines.append(f"  a step at those rates: {roof['limit_s'] * 1e3:.0f} ms of the {roof['step_s'] * 1e3:.0f} ms measured "
                 f"({roof['share']:.0%} of the shape-matched limit)")
    return lines
