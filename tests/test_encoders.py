"""Object encoders (PointNet++, PTv3-style): shapes, invariances, sampling/grouping primitives,
space-filling curves, gradients, config round trip, devices, and the inference vs training paths."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from opengraspgen.config import ParamsError
from opengraspgen.model.encoders import (
    DEFAULT_ENCODER_CONFIG,
    EncoderConfig,
    build_encoder,
    encoder_config_from_dict,
)
from opengraspgen.model.pointnet2 import ball_query, farthest_point_sample, gather_points
from opengraspgen.model.ptv3 import (
    hilbert_code,
    lexicographic_rank,
    morton_code,
    serialization_code,
)

KINDS = ["pointnet2", "ptv3"]


def _config(kind: str) -> EncoderConfig:
    return dataclasses.replace(DEFAULT_ENCODER_CONFIG, kind=kind)


def _encoder(kind: str, seed: int = 0) -> torch.nn.Module:
    torch.manual_seed(seed)
    return build_encoder(_config(kind))


def box_cloud(n: int, size=(0.33, 0.2, 0.13), seed: int = 0) -> torch.Tensor:
    """n points uniform on the surface of a box (kappa-scaled units), centred on their mean."""
    g = torch.Generator().manual_seed(seed)
    s = torch.tensor(size)
    areas = torch.tensor([s[1] * s[2], s[0] * s[2], s[0] * s[1]]).repeat_interleave(2)
    face = torch.multinomial(areas, n, replacement=True, generator=g)
    p = (torch.rand(n, 3, generator=g) - 0.5) * s
    ax = face // 2
    p[torch.arange(n), ax] = ((face % 2) * 2 - 1.0) * s[ax] / 2
    return p - p.mean(0)


def sphere_cloud(n: int, radius: float = 0.15, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    v = torch.randn(n, 3, generator=g)
    p = radius * v / v.norm(dim=1, keepdim=True)
    return p - p.mean(0)


# --------------------------------------------------------------------------------------------
# encoders end to end


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [2048, 300, 16])
def test_output_shape_and_finite(kind, n):
    # 300 and 16 are fewer points than npoints[0] (512) and than nsample: accepted, every point
    # becomes a centre (documented choice, instead of a ValueError)
    enc = _encoder(kind).eval()
    x = torch.stack([box_cloud(n, seed=1), sphere_cloud(n, seed=2)])
    with torch.inference_mode():
        out = enc(x)
    assert enc.out_dim == _config(kind).out_dim == 256
    assert out.shape == (2, enc.out_dim)
    assert out.dtype == torch.float32
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("kind", KINDS)
def test_bad_input_shape_raises(kind):
    enc = _encoder(kind)
    with pytest.raises(ValueError, match="expected points of shape"):
        enc(torch.zeros(2, 100, 2))
    with pytest.raises(ValueError, match="expected points of shape"):
        enc(torch.zeros(100, 3))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [2048, 777])
def test_permutation_invariance(kind, n):
    enc = _encoder(kind).eval()
    x = torch.stack([box_cloud(n, seed=3), sphere_cloud(n, seed=4)])
    g = torch.Generator().manual_seed(5)
    perm = torch.stack([torch.randperm(n, generator=g) for _ in range(2)])
    xp = x.gather(1, perm.unsqueeze(-1).expand(-1, -1, 3))
    if kind == "ptv3":  # several points share a stage-0 voxel: the tie-break is exercised
        gs = DEFAULT_ENCODER_CONFIG.ptv3.grid_size
        grid = torch.floor((x[0] - x[0].amin(0)) / gs).long()
        assert len(torch.unique(morton_code(grid))) < 0.9 * n
    with torch.inference_mode():
        a, b = enc(x), enc(xp)
    torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)


def test_pointnet2_sliced_inference_matches_autograd_path():
    # without autograd the SA MLPs run over slices of the centres; same numbers as in training
    enc = _encoder("pointnet2").eval()
    x = torch.stack([box_cloud(2048, seed=13), sphere_cloud(2048, seed=14)])
    with torch.inference_mode():
        sliced = enc(x)
    whole = enc(x).detach()
    torch.testing.assert_close(sliced, whole, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("kind", KINDS)
def test_embedding_independent_of_batch(kind):
    # LayerNorm, not BatchNorm: an object's embedding does not depend on its batch mates
    enc = _encoder(kind).train()
    x = torch.stack(
        [box_cloud(1024, seed=6), sphere_cloud(1024, seed=7), box_cloud(1024, (0.1, 0.1, 0.4))]
    )
    with torch.no_grad():
        both = enc(x)
        one = enc(x[1:2])
    torch.testing.assert_close(both[1:2], one, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("kind", KINDS)
def test_embedding_depends_on_shape_and_gradients_reach_all_parameters(kind):
    enc = _encoder(kind).train()
    x = torch.stack(
        [
            box_cloud(1024, seed=8),
            box_cloud(1024, seed=9),
            sphere_cloud(1024, seed=10),
            sphere_cloud(1024, seed=11),
        ]
    )
    out = enc(x)
    d = torch.cdist(out.detach(), out.detach())
    # a box and a sphere differ clearly more than two samplings of the same shape (after random
    # init the embeddings share a large common component, so compare distances, not directions)
    assert d[0, 2] > 1.5 * max(d[0, 1], d[2, 3]), d
    assert (out[0] - out[2]).abs().max() > 1e-2
    out.sum().backward()
    missing = [name for name, p in enc.named_parameters() if p.grad is None]
    assert not missing, missing
    zero = [name for name, p in enc.named_parameters() if not p.grad.abs().sum() > 0]
    assert not zero, zero
    assert all(torch.isfinite(p.grad).all() for p in enc.parameters())
    n_params = sum(p.numel() for p in enc.parameters())
    assert n_params <= 2_000_000, n_params


@pytest.mark.parametrize("kind", KINDS)
def test_respects_input_dtype_on_cpu(kind):
    enc = _encoder(kind).eval()
    x = box_cloud(500)[None]
    with torch.inference_mode():
        out32 = enc(x)
        out64 = enc.double()(x.double())
    assert out32.dtype == torch.float32 and out32.device.type == "cpu"
    assert out64.dtype == torch.float64
    torch.testing.assert_close(out64.float(), out32, atol=1e-3, rtol=1e-3)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
@pytest.mark.parametrize("kind", KINDS)
def test_cuda_matches_cpu(kind):
    enc = _encoder(kind).eval()
    x = torch.stack([box_cloud(2048, seed=11), sphere_cloud(2048, seed=12)])
    with torch.inference_mode():
        ref = enc(x)
        out = enc.cuda()(x.cuda())
    assert out.device.type == "cuda"
    torch.testing.assert_close(out.cpu(), ref, atol=1e-3, rtol=1e-3)


# --------------------------------------------------------------------------------------------
# farthest point sampling and ball query


def test_fps_distinct_starts_farthest_from_centroid_and_covers():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(2, 4096, 3, generator=g) - 0.5  # uniform cube
    idx = farthest_point_sample(x, 256)
    assert idx.shape == (2, 256) and idx.dtype == torch.long
    xn = x.double().numpy()
    for b in range(2):
        assert len(set(idx[b].tolist())) == 256
        far = np.argmax(((xn[b] - xn[b].mean(0)) ** 2).sum(-1))
        assert idx[b, 0].item() == far

    def covering_radius(sel: torch.Tensor) -> float:
        d = torch.cdist(x[0], x[0, sel])  # (N, S)
        return d.min(1).values.max().item()

    fps_r = covering_radius(idx[0])
    rand_r = min(covering_radius(torch.randperm(4096, generator=g)[:256]) for _ in range(5))
    assert fps_r < 0.7 * rand_r, (fps_r, rand_r)
    # greedy 2-approximation: the covering radius is at most the closest pair of chosen points
    sep = torch.cdist(x[0, idx[0]], x[0, idx[0]]) + torch.eye(256) * 10
    assert fps_r <= sep.min().item() + 1e-6
    # greedy property: each new point is the farthest from those already chosen
    sel = idx[0, :20]
    for i in range(1, 20):
        d = torch.cdist(x[0], x[0, sel[:i]]).min(1).values
        assert d[sel[i]] == pytest.approx(d.max().item(), abs=1e-5)


def test_fps_all_points_is_a_permutation_and_too_many_raises():
    x = torch.rand(1, 50, 3)
    assert sorted(farthest_point_sample(x, 50)[0].tolist()) == list(range(50))
    with pytest.raises(ValueError, match="npoint"):
        farthest_point_sample(x, 51)


def test_ball_query_matches_brute_force():
    g = torch.Generator().manual_seed(1)
    x = torch.rand(2, 200, 3, generator=g) - 0.5
    centres = gather_points(x, torch.randint(0, 200, (2, 25), generator=g))
    centres[:, -3:] = torch.tensor([2.0, 2.0, 2.0])  # far away: empty balls, all padding
    r, k = 0.15, 8
    idx = ball_query(x, centres, r, k)
    assert idx.shape == (2, 25, k)
    xn, cn = x.double().numpy(), centres.double().numpy()
    for b in range(2):
        for s in range(25):
            d = ((xn[b] - cn[b, s]) ** 2).sum(-1)
            order = np.argsort(d, kind="stable")
            nearest = order[0]
            inside = [j for j in order[:k] if d[j] <= r * r]
            expected = sorted(inside + [nearest] * (k - len(inside)))
            got = idx[b, s].tolist()
            assert sorted(got) == expected
            for j in got:  # within the radius, or the padding nearest point
                assert d[j] <= r * r + 1e-6 or j == nearest


def test_ball_query_prefers_nearest_when_crowded():
    x = torch.tensor([[[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0], [0.5, 0, 0]]])
    idx = ball_query(x, x[:, :1], radius=0.1, nsample=2)
    assert idx[0, 0].tolist() == [0, 1]


# --------------------------------------------------------------------------------------------
# space-filling curves


def _cube(bits: int) -> torch.Tensor:
    r = torch.arange(2**bits)
    return torch.stack(torch.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)


def test_morton_code_known_values_and_locality():
    # bit order: x -> bit 0, y -> bit 1, z -> bit 2 of each 3-bit group
    pts = torch.tensor(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [2, 0, 0], [0, 2, 0], [3, 5, 7]]
    )
    assert morton_code(pts).tolist() == [0, 1, 2, 4, 7, 8, 16, 431]
    assert morton_code(torch.tensor([[2**20, 0, 0]])).item() == 2**60
    g = _cube(3)
    codes = morton_code(g)
    assert torch.equal(codes.sort().values, torch.arange(512))  # a bijection on the cube
    ordered = g[codes.argsort()]
    # every aligned run of 8 consecutive codes is one 2x2x2 cell, of 64 one 4x4x4 cell
    for run in (8, 64):
        blocks = ordered.view(-1, run, 3)
        assert ((blocks.amax(1) - blocks.amin(1)) == round(run ** (1 / 3)) - 1).all()
    step = (ordered[1:] - ordered[:-1]).abs().sum(-1).float().mean()
    rand = g[torch.randperm(512)]
    assert step < 0.5 * (rand[1:] - rand[:-1]).abs().sum(-1).float().mean()
    trans = serialization_code(g, "z-trans", 3)
    assert torch.equal(trans, morton_code(g[:, [1, 0, 2]]))


@pytest.mark.parametrize("order", ["hilbert", "hilbert-trans"])
def test_hilbert_code_is_a_face_adjacent_path(order):
    g = _cube(3)
    codes = serialization_code(g, order, 3)
    assert torch.equal(codes.sort().values, torch.arange(512))
    ordered = g[codes.argsort()]
    assert ((ordered[1:] - ordered[:-1]).abs().sum(-1) == 1).all()
    assert hilbert_code(torch.tensor([[0, 0, 0]]), 3).item() == 0


def test_lexicographic_rank_breaks_voxel_ties_by_exact_coordinates():
    x = torch.tensor([[[0.3, 0.1, 0.0], [0.1, 0.9, 0.0], [0.1, 0.2, 0.5], [0.1, 0.2, 0.4]]])
    assert lexicographic_rank(x)[0].tolist() == [3, 2, 1, 0]


# --------------------------------------------------------------------------------------------
# configs


@pytest.mark.parametrize("kind", KINDS)
def test_config_round_trips_through_json(kind):
    cfg = _config(kind)
    back = encoder_config_from_dict(json.loads(json.dumps(dataclasses.asdict(cfg))))
    assert back == cfg
    assert back.out_dim == cfg.out_dim
    assert build_encoder(back).out_dim == cfg.out_dim


def test_config_from_dict_is_strict():
    d = dataclasses.asdict(DEFAULT_ENCODER_CONFIG)
    with pytest.raises(ParamsError, match="unknown key"):
        encoder_config_from_dict({**d, "extra": 1})
    bad = json.loads(json.dumps(d))
    bad["ptv3"]["num_heads"] = [5, 8, 16]  # 64 channels do not split into 5 heads
    with pytest.raises(ParamsError, match="heads"):
        encoder_config_from_dict(bad)
    bad = json.loads(json.dumps(d))
    bad["pointnet2"]["radii"] = [0.1]
    with pytest.raises(ParamsError, match="same length"):
        encoder_config_from_dict(bad)
    with pytest.raises(ParamsError, match="must be one of"):
        encoder_config_from_dict({**d, "kind": "dgcnn"})


# --------------------------------------------------------------------------------------------
# the inference and training paths (what the old printed timing ran, now asserted)


@pytest.mark.parametrize("kind", KINDS)
def test_inference_matches_training_forward_and_one_step_lowers_the_loss(kind):
    """Eval + inference_mode on one cloud gives the train-mode autograd numbers of a batch (no
    dropout or batch statistics anywhere), and one small gradient step on a regression loss lowers
    it by the first-order amount lr |g|^2 (gradients consistent with a deterministic forward)."""
    enc = _encoder(kind)
    batch = torch.stack([box_cloud(1024, seed=s) for s in range(3)] + [sphere_cloud(1024, seed=3)])
    enc.eval()
    with torch.inference_mode():
        fwd = enc(batch[:1])
    enc.train()
    out = enc(batch)
    torch.testing.assert_close(fwd, out[:1].detach(), atol=1e-5, rtol=1e-5)
    target = torch.randn(out.shape, generator=torch.Generator().manual_seed(0))

    def loss() -> torch.Tensor:
        return (enc(batch) - target).pow(2).mean()

    before = loss()
    enc.zero_grad(set_to_none=True)
    before.backward()
    g2 = sum(p.grad.pow(2).sum() for p in enc.parameters())
    lr = 1e-3 / float(g2)  # a step of squared length lr^2 g2: first order decrease lr * g2 = 1e-3
    with torch.no_grad():
        for p in enc.parameters():
            p -= lr * p.grad
        after = loss()
    assert float(before.detach() - after) == pytest.approx(1e-3, rel=0.3)
