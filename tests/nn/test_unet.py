"""The DVAO U-Net and its six injection strategies: shapes, range, gradients, caching, precision."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from nn_inputs import inputs_for, sample_inputs

from dvao.errors import DvaoError
from dvao.nn import INJECTIONS, ModelConfig, build_model, count_parameters
from dvao.nn.blocks import ConvBlock, downsample

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny(injection: str, size: int = 16, **kw) -> torch.nn.Module:
    torch.manual_seed(0)
    return build_model(ModelConfig(injection=injection, filters=4, max_filters=32, size=size, **kw))


@pytest.mark.parametrize("size", [16, 32])
@pytest.mark.parametrize("injection", INJECTIONS)
def test_shape_and_range(injection, size):
    model = tiny(injection, size)
    x = inputs_for(model, sample_inputs(size, batch=2))
    with torch.no_grad():
        ao = model(**x)
    assert ao.shape == (2, 1, size, size, size) and ao.dtype == torch.float32
    assert float(ao.min()) > 0.0 and float(ao.max()) < 1.0
    # the two batch items differ (the network is not ignoring its input)
    assert float((ao[0] - ao[1]).abs().max()) > 1e-4


def test_declared_inputs():
    need = {name: set(tiny(name).inputs) for name in INJECTIONS}
    assert need["preclassified"] == {"opacity"}
    assert need["global-concat"] == {"intensity", "opacity"}
    assert need["latent-concat-texture"] == need["adain-texture"] == {"intensity", "tf_texture"}
    assert (
        need["latent-concat-points"]
        == need["adain-points"]
        == {"intensity", "tf_points", "tf_points_mask"}
    )


def test_paper_filter_schedule():
    # Fig. 2: 128³×16, 64³×32, 32³×64, 16³×128, 8³×256, 4³×512, 2³×512, 1×512
    cfg = ModelConfig(size=128, filters=16)
    assert cfg.level_filters() == [16, 32, 64, 128, 256, 512, 512, 512]
    assert ModelConfig(size=64, filters=8, max_filters=64).level_filters() == [
        8,
        16,
        32,
        64,
        64,
        64,
        64,
    ]


@pytest.mark.parametrize(
    "injection", ["adain-texture", "adain-points", "latent-concat-texture", "latent-concat-points"]
)
def test_gradients_reach_extractor_and_adain(injection):
    model = tiny(injection)
    x = inputs_for(model, sample_inputs(16))
    model(**x).mean().backward()
    extractor = model.injection.extractor
    for name, p in extractor.named_parameters():
        assert p.grad is not None and float(p.grad.abs().sum()) > 0, name
    if injection.startswith("adain"):
        mlps = [m for m in model.decoder.modules() if hasattr(m, "mlp")]
        assert len(mlps) == 2 * len(model.decoder)
        for m in mlps:
            for p in m.mlp.parameters():
                assert float(p.grad.abs().sum()) > 0


@pytest.mark.parametrize("injection", INJECTIONS)
def test_cached_encoding_decode_equals_forward(injection):
    model = tiny(injection).eval()
    x = sample_inputs(16, batch=2)
    with torch.no_grad():
        full = model(**inputs_for(model, x))
        enc = model.encode(**{model.injection.encoder_input: x[model.injection.encoder_input]})
        again = model.decode(enc, **{k: x[k] for k in model.decode_inputs})
        # a different TF on the same cached encoding gives a different answer, for TF strategies
        y = sample_inputs(16, batch=2, seed=5)
        other = model.decode(enc, **{k: y[k] for k in model.decode_inputs})
    torch.testing.assert_close(again, full, atol=1e-6, rtol=0)
    if injection != "preclassified":
        assert "intensity" == model.injection.encoder_input
        assert float((other - full).abs().max()) > 1e-7  # AdaIN starts near identity


@pytest.mark.parametrize("injection", ["preclassified", "adain-points"])
def test_bf16_autocast_close_to_fp32(injection):
    model = tiny(injection).eval()
    x = inputs_for(model, sample_inputs(16, batch=1))
    with torch.no_grad():
        ref = model(**x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = model(**x)
    assert low.dtype == torch.float32
    diff = (low - ref).abs()
    assert float(diff.max()) < 0.03 and float(diff.mean()) < 0.01


def test_pointwise_block_is_3x3x3_at_one_voxel():
    # A zero-padded 3×3×3 conv on a 1³ input is a 1×1×1 conv with the centre taps.
    torch.manual_seed(1)
    x = torch.randn(2, 6, 1, 1, 1)
    conv = torch.nn.Conv3d(6, 5, 3, padding=1)
    point = torch.nn.Conv3d(6, 5, 1)
    with torch.no_grad():
        point.weight.copy_(conv.weight[:, :, 1:2, 1:2, 1:2])
        point.bias.copy_(conv.bias)
    torch.testing.assert_close(point(x), conv(x))
    block = ConvBlock(6, 5, pointwise=True)
    assert block.conv1.kernel_size == (1, 1, 1) and block.norm1 is None


def test_trilinear_downsample_is_interpolation():
    x = torch.randn(1, 3, 8, 8, 8)
    ref = F.interpolate(x, scale_factor=0.5, mode="trilinear", align_corners=False)
    torch.testing.assert_close(downsample(x, "trilinear"), ref)
    ref = F.interpolate(x, scale_factor=0.5, mode="nearest")
    torch.testing.assert_close(downsample(x, "nearest"), ref)


@pytest.mark.parametrize("options", [dict(block_order="authors"), dict(downsample="nearest")])
def test_authors_variants_run(options):
    model = tiny("preclassified", **options)
    ao = model(**inputs_for(model, sample_inputs(16)))
    assert ao.shape == (1, 1, 16, 16, 16)


def test_smallest_grid():
    model = build_model(ModelConfig(filters=2, size=2))
    assert model(opacity=torch.rand(1, 1, 2, 2, 2)).shape == (1, 1, 2, 2, 2)


def test_config_round_trip_and_counts():
    cfg = ModelConfig(
        injection="adain-texture",
        filters=8,
        max_filters=64,
        size=32,
        downsample="nearest",
        block_order="authors",
    )
    assert ModelConfig.from_dict(cfg.to_dict()) == cfg
    a, b = build_model(cfg), build_model(ModelConfig.from_dict(cfg.to_dict()))
    assert count_parameters(a) == count_parameters(b) > 0
    # first block by hand: convs 8·1·27 + 8 and 8·8·27 + 8; authors order normalises the
    # block input (1 channel) and the first conv output (8): IN γ, β for 1 + 8 channels
    first = a.encoder[0]
    assert count_parameters(first) == (8 * 27 + 8) + (8 * 8 * 27 + 8) + 2 * (1 + 8)


@pytest.mark.parametrize(
    "bad",
    [
        dict(injection="preclasified"),
        dict(size=48),
        dict(size=0),
        dict(filters=0),
        dict(filters=32, max_filters=16),
        dict(downsample="cubic"),
        dict(block_order="x"),
    ],
)
def test_bad_config(bad):
    with pytest.raises(DvaoError):
        ModelConfig(**bad)
    with pytest.raises(DvaoError):
        ModelConfig.from_dict({"injection": "preclassified", "colour": 1})


def test_bad_inputs():
    model = tiny("adain-points")
    x = inputs_for(model, sample_inputs(16))
    with pytest.raises(DvaoError, match="needs input"):
        model(intensity=x["intensity"])
    with pytest.raises(DvaoError, match="does not take"):
        model(**x, opacity=x["intensity"])
    with pytest.raises(DvaoError, match="shape"):
        model(**{**x, "intensity": torch.rand(1, 1, 8, 16, 16)})
    bad = x["intensity"].clone()
    bad[0, 0, 1, 2, 3] = float("nan")
    with pytest.raises(DvaoError, match="NaN"):
        model(**{**x, "intensity": bad})
    with pytest.raises(DvaoError, match="valid point"):
        model(**{**x, "tf_points_mask": torch.zeros_like(x["tf_points_mask"])})
    with pytest.raises(DvaoError, match="batch"):
        model(**{**x, "intensity": torch.rand(2, 1, 16, 16, 16)})


def test_half_precision_downsample_is_the_mean():
    x = torch.randn(1, 3, 8, 8, 8).to(torch.bfloat16)
    ref = F.avg_pool3d(x.float(), 2)
    for t in (x, x.contiguous(memory_format=torch.channels_last_3d)):
        y = downsample(t, "trilinear")
        assert y.dtype == torch.bfloat16
        torch.testing.assert_close(y.float(), ref, atol=0.02, rtol=0.01)


def test_inference_leaves_inputs_and_skips_intact():
    # Mish runs in place without autograd; it must not touch the caller's tensors.
    model = tiny("global-concat").eval()
    x = inputs_for(model, sample_inputs(16))
    copies = {k: v.clone() for k, v in x.items()}
    with torch.inference_mode():
        a = model(**x)
        b = model(**x)
    for k in x:
        assert torch.equal(x[k], copies[k])
    torch.testing.assert_close(a, b, atol=0, rtol=0)
    model.train()
    # Inference convolves with oneDNN at every size (dvao.nn.blocks.Conv3d), training with
    # torch's choice of kernel: float32 rounding apart, the same.
    torch.testing.assert_close(model(**x).detach(), a, atol=1e-5, rtol=0)


def test_the_preclassified_network_cannot_see_the_opacitys_scale():
    """The paper's network normalises each channel per volume right after its first convolution
    (instance normalisation), so a global factor on every opacity cancels (docs/reproduction.md,
    "Why the level comes last"): for any weights the output barely moves, while the true AO
    darkens with the factor."""
    from dvao.nn import DVAONet, ModelConfig

    torch.manual_seed(0)
    net = DVAONet(ModelConfig(injection="preclassified", filters=4, max_filters=16, size=16)).eval()
    opacity = sample_inputs(16)["opacity"] * 0.5
    with torch.inference_mode():
        base = net(opacity=opacity)
        for k in (0.5, 1.5):
            other = net(opacity=opacity * k)
            assert (other - base).abs().mean() < 1e-3  # the normalisation epsilon only: ~1e-4
        # an offset is not a scale: the borders' zero padding makes it visible
        shifted = net(opacity=(opacity + 0.3).clamp(0, 1))
    assert (shifted - base).abs().mean() > 10 * (other - base).abs().mean()


def test_the_mean_only_first_norm_sees_the_opacitys_scale():
    """The ``first_norm="mean"`` variant keeps the scale through the first nonlinearity: a global
    factor on the opacity changes its output (and its weights are the paper network's names)."""
    from dvao.nn import DVAONet, ModelConfig

    torch.manual_seed(0)
    config = ModelConfig(injection="preclassified", filters=4, max_filters=16, size=16)
    variant = ModelConfig(**{**config.to_dict(), "first_norm": "mean"})
    assert ModelConfig.from_dict(variant.to_dict()) == variant
    paper, net = DVAONet(config).eval(), DVAONet(variant).eval()
    assert net.state_dict().keys() == paper.state_dict().keys()
    opacity = sample_inputs(16)["opacity"] * 0.5
    with torch.inference_mode():
        base = net(opacity=opacity)
        assert (net(opacity=opacity * 1.5) - base).abs().mean() > 1e-3
    with pytest.raises(DvaoError, match="first_norm"):
        ModelConfig(first_norm="group")


def test_the_level_variant_gives_the_decoder_the_inputs_level():
    """``level="adain"``: the input's mean and its log condition every decoder block, so a global
    factor on the opacity changes the output, through the cached encoding too; the encoder's
    weights keep the paper network's names and shapes."""
    from dvao.nn import DVAONet, ModelConfig
    from dvao.nn.unet import LEVEL_EPS, input_level

    torch.manual_seed(0)
    config = ModelConfig(injection="preclassified", filters=4, max_filters=16, size=16)
    variant = ModelConfig(**{**config.to_dict(), "level": "adain"})
    assert ModelConfig.from_dict(variant.to_dict()) == variant
    assert variant.describe() == "DVAO preclassified, F=4, cap 16, 16³ input; variant: level adain"
    assert config.describe() == "DVAO preclassified, F=4, cap 16, 16³ input"
    old = config.to_dict()
    del old["level"]  # a config written before the field existed reads as the paper's
    assert ModelConfig.from_dict(old) == config
    paper, net = DVAONet(config).eval(), DVAONet(variant).eval()
    enc = {k: v.shape for k, v in paper.state_dict().items() if k.startswith("encoder.")}
    assert {k: v.shape for k, v in net.state_dict().items() if k.startswith("encoder.")} == enc
    # the AdaIN's last layer starts 100× scaled down: move it so the level matters at once
    with torch.no_grad():
        for block in net.decoder:
            for norm in (block.norm1, block.norm2):
                norm.mlp[-1].weight.mul_(100.0)
    opacity = sample_inputs(16)["opacity"] * 0.5
    level = input_level(opacity)
    m = opacity.mean(dim=(1, 2, 3, 4))
    torch.testing.assert_close(level, torch.stack([m, torch.log(m + LEVEL_EPS)], 1))
    with torch.inference_mode():
        base = net(opacity=opacity)
        scaled = net(opacity=opacity * 1.5)
        still = (paper(opacity=opacity * 1.5) - paper(opacity=opacity)).abs().mean()
        assert still < 1e-4 and (scaled - base).abs().mean() > 1e-3 > 10 * still
        torch.testing.assert_close(net.decode(net.encode(opacity=opacity)), base)
    with pytest.raises(DvaoError, match="level"):
        ModelConfig(level="film")
