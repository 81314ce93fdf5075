import pytest
import torch
import torch.nn.functional as F

from lambert_tutorial.bert import BertEncoder, MLMHead, MultiHeadSelfAttention
from lambert_tutorial.config import BertConfig


@pytest.fixture(scope="module")
def tokens(tokenizer, real_observations):
    images, missions = real_observations
    return tokenizer.encode(images[::500], missions[::500])  # 24 sequences, missions of 4 to 6 words


def test_default_config_is_the_papers():
    cfg = BertConfig()
    assert (cfg.d_model, cfg.n_heads, cfg.n_layers) == (64, 4, 3)


def test_attention_equals_scaled_dot_product_attention(tokens):
    torch.manual_seed(0)
    attention = MultiHeadSelfAttention(BertConfig())
    x = torch.randn(len(tokens), tokens.input_ids.shape[1], 64)
    out, weights = attention(x, tokens.pad_mask, need_weights=True)
    # reference: the same projections, then PyTorch's own attention with the [PAD] keys masked
    q, k, v = attention.qkv(x).chunk(3, dim=-1)
    heads = lambda t: t.unflatten(-1, (4, 16)).transpose(1, 2)  # (B, L, d) -> (B, heads, L, d_head)
    ref = F.scaled_dot_product_attention(heads(q), heads(k), heads(v), attn_mask=~tokens.pad_mask[:, None, None, :])
    ref = attention.out(ref.transpose(1, 2).flatten(2))
    torch.testing.assert_close(out, ref)
    fast, none = attention(x, tokens.pad_mask, need_weights=False)
    torch.testing.assert_close(fast, ref)
    assert none is None and weights.shape == (len(tokens), 4, tokens.input_ids.shape[1], tokens.input_ids.shape[1])


def test_weights_on_pad_keys_are_exactly_zero_and_rows_sum_to_one(tokenizer, tokens):
    torch.manual_seed(0)
    encoder = BertEncoder(BertConfig(), tokenizer.vocab_size, tokenizer.seq_len)
    assert tokens.pad_mask.any(), "the fixture needs sequences with padding"
    _, attentions = encoder(tokens, need_weights=True)
    assert len(attentions) == 3
    for weights in attentions:
        assert weights.shape == (len(tokens), 4, tokenizer.seq_len, tokenizer.seq_len)
        pad_keys = tokens.pad_mask[:, None, None, :].expand_as(weights)
        assert (weights[pad_keys] == 0).all()
        torch.testing.assert_close(weights.sum(-1), torch.ones(weights.shape[:-1]))


def test_pad_token_ids_do_not_change_outputs_at_other_positions(tokenizer, tokens):
    torch.manual_seed(0)
    encoder = BertEncoder(BertConfig(), tokenizer.vocab_size, tokenizer.seq_len).eval()
    changed = tokens[:]
    changed.input_ids = tokens.input_ids.clone()
    changed.input_ids[tokens.pad_mask] = tokenizer.token_to_id["ball"]
    a, _ = encoder(tokens)
    b, _ = encoder(changed)
    keep = ~tokens.pad_mask
    torch.testing.assert_close(a[keep], b[keep], rtol=0, atol=1e-6)
    assert not torch.allclose(a[~keep], b[~keep])  # the PAD positions themselves did change


def test_gradients_reach_every_parameter(tokenizer, tokens):
    torch.manual_seed(0)
    cfg = BertConfig()
    encoder = BertEncoder(cfg, tokenizer.vocab_size, tokenizer.seq_len)
    head = MLMHead(cfg, tokenizer.vocab_size)
    hidden, _ = encoder(tokens)
    logits = head(hidden)
    assert logits.shape == (len(tokens), tokenizer.seq_len, tokenizer.vocab_size)
    # a loss that touches both segments and every vocabulary row
    (logits.pow(2).mean() + hidden[:, 0].sum()).backward()
    params = list(encoder.named_parameters()) + list(head.named_parameters())
    missing = [name for name, p in params if p.grad is None or not p.grad.abs().sum() > 0]
    # token rows of ids that never occur get no gradient from a lookup; every other parameter must
    used = torch.zeros(tokenizer.vocab_size, dtype=torch.bool)
    used[tokens.input_ids.unique()] = True
    assert missing == [], missing
    assert (encoder.embeddings.token.weight.grad[used].abs().sum(1) > 0).all()


@pytest.mark.parametrize("pre_ln", [False, True])
def test_last_layer_on_read_out_rows_equals_the_full_encoder_there(tokenizer, tokens, pre_ln):
    torch.manual_seed(0)
    encoder = BertEncoder(BertConfig(pre_ln=pre_ln), tokenizer.vocab_size, tokenizer.seq_len)
    read_out = torch.randint(0, tokenizer.seq_len, (len(tokens), 5))
    read_out[:, 0] = 0
    full, _ = encoder(tokens)
    rows, _ = encoder(tokens, read_out=read_out)  # (B, 5, d)
    reference = full.gather(1, read_out[..., None].expand(-1, -1, full.shape[-1]))
    torch.testing.assert_close(rows, reference)
    weights = torch.randn_like(rows)  # the same loss on both paths gives the same gradients
    grads = [torch.autograd.grad((out * weights).sum(), list(encoder.parameters())) for out in (rows, reference)]
    for name, fast, ref in zip(dict(encoder.named_parameters()), *grads):
        torch.testing.assert_close(fast, ref, msg=lambda m: f"{name}: {m}")


def test_heads_must_divide_width():
    with pytest.raises(ValueError, match="d_model=64 is not divisible by n_heads=5"):
        MultiHeadSelfAttention(BertConfig(n_heads=5))


def test_pre_ln_puts_layer_norm_before_each_sublayer_and_one_after_the_last_layer(tokenizer, tokens):
    torch.manual_seed(0)
    encoder = BertEncoder(BertConfig(pre_ln=True), tokenizer.vocab_size, tokenizer.seq_len)
    layer, x = encoder.layers[0], torch.randn(len(tokens), tokenizer.seq_len, 64)
    h = x + layer.attention(layer.norm1(x), tokens.pad_mask)[0]
    torch.testing.assert_close(layer(x, tokens.pad_mask)[0], h + layer.ffn(layer.norm2(h)))
    hidden, _ = encoder(tokens)
    torch.testing.assert_close(hidden.mean(-1), torch.zeros(hidden.shape[:2]), atol=1e-5, rtol=0)  # final LN


def test_shared_embeddings_give_a_word_and_its_vision_token_one_vector(tokenizer):
    torch.manual_seed(0)
    shared = BertEncoder(BertConfig(shared_embeddings=True), tokenizer.vocab_size, tokenizer.seq_len,
                         tokenizer.shared_embedding_ids()).embeddings
    ids = torch.tensor([[tokenizer.token_to_id[t] for t in ("red", "color:red", "door", "type:door", "key", "go")]])
    vectors = shared.token(shared.embedding_ids[ids])[0]
    torch.testing.assert_close(vectors[0], vectors[1])
    torch.testing.assert_close(vectors[2], vectors[3])
    assert not torch.allclose(vectors[4], vectors[5]) and not torch.allclose(vectors[0], vectors[2])
    separate = BertEncoder(BertConfig(), tokenizer.vocab_size, tokenizer.seq_len).embeddings
    assert not torch.allclose(*separate.token(ids[0, :2]))
