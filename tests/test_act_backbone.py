"""The project's ResNet-18: frozen batch norm, output size, torchvision-format weight loading."""

import pytest
import torch
from safetensors.torch import save_file

from humdex.errors import AssetError
from humdex.policy.act.backbone import FrozenBatchNorm2d, ResNet18Backbone, load_torchvision_weights

torch.set_num_threads(1)


def torchvision_resnet18_state_dict(seed: int = 0) -> dict[str, torch.Tensor]:
    """Random tensors under torchvision's resnet18 names and shapes (written from its naming
    convention, not from our module, so a renamed parameter in the backbone fails the test)."""
    g = torch.Generator().manual_seed(seed)
    state: dict[str, torch.Tensor] = {}

    def bn(prefix, c):
        state[f"{prefix}.weight"] = torch.rand(c, generator=g) + 0.5
        state[f"{prefix}.bias"] = torch.randn(c, generator=g) * 0.1
        state[f"{prefix}.running_mean"] = torch.randn(c, generator=g) * 0.1
        state[f"{prefix}.running_var"] = torch.rand(c, generator=g) + 0.5
        state[f"{prefix}.num_batches_tracked"] = torch.tensor(0)

    state["conv1.weight"] = torch.randn(64, 3, 7, 7, generator=g) * 0.05
    bn("bn1", 64)
    in_ch = 64
    for stage, out_ch in enumerate((64, 128, 256, 512), start=1):
        for block in range(2):
            p = f"layer{stage}.{block}"
            cin = in_ch if block == 0 else out_ch
            state[f"{p}.conv1.weight"] = torch.randn(out_ch, cin, 3, 3, generator=g) * 0.05
            bn(f"{p}.bn1", out_ch)
            state[f"{p}.conv2.weight"] = torch.randn(out_ch, out_ch, 3, 3, generator=g) * 0.05
            bn(f"{p}.bn2", out_ch)
            if block == 0 and stage > 1:
                state[f"{p}.downsample.0.weight"] = (
                    torch.randn(out_ch, cin, 1, 1, generator=g) * 0.05
                )
                bn(f"{p}.downsample.1", out_ch)
        in_ch = out_ch
    state["fc.weight"] = torch.randn(1000, 512, generator=g)
    state["fc.bias"] = torch.randn(1000, generator=g)
    return state


def test_frozen_batchnorm_equals_eval_batchnorm():
    bn = torch.nn.BatchNorm2d(8).eval()
    bn.running_mean.uniform_(-1, 1)
    bn.running_var.uniform_(0.5, 2)
    bn.weight.data.uniform_(0.5, 2)
    bn.bias.data.uniform_(-1, 1)
    frozen = FrozenBatchNorm2d(8)
    for name in ("weight", "bias", "running_mean", "running_var"):
        getattr(frozen, name).copy_(getattr(bn, name).detach())
    x = torch.randn(2, 8, 5, 5)
    assert torch.allclose(frozen(x), bn(x), atol=1e-5)
    assert not list(frozen.parameters())  # nothing to train


def test_feature_map_is_stride_32():
    out = ResNet18Backbone()(torch.randn(1, 3, 96, 128))
    assert out.shape == (1, 512, 3, 4)


@pytest.mark.parametrize("fmt", ["safetensors", "pth"])
def test_loads_torchvision_weights_by_name(tmp_path, fmt):
    state = torchvision_resnet18_state_dict()
    path = tmp_path / f"resnet18.{fmt}"
    if fmt == "safetensors":
        save_file(state, str(path))
    else:
        torch.save(state, path)
    backbone = ResNet18Backbone()
    report = load_torchvision_weights(backbone, path)
    assert not report.missing and not report.unexpected
    assert {"fc.weight", "fc.bias"} <= set(report.ignored)
    own = backbone.state_dict()
    assert report.loaded == len(own)
    for key, value in own.items():
        assert torch.equal(value, state[key]), key


def test_mismatched_files_are_reported_by_key(tmp_path):
    state = torchvision_resnet18_state_dict()
    del state["layer3.1.conv2.weight"]
    state["layer5.0.conv1.weight"] = torch.zeros(1)
    path = tmp_path / "bad.safetensors"
    save_file(state, str(path))
    with pytest.raises(AssetError) as err:
        load_torchvision_weights(ResNet18Backbone(), path)
    assert "layer3.1.conv2.weight" in str(err.value) and "layer5.0.conv1.weight" in str(err.value)
    report = load_torchvision_weights(ResNet18Backbone(), path, strict=False)
    assert report.missing == ["layer3.1.conv2.weight"] and report.unexpected == [
        "layer5.0.conv1.weight"
    ]
    state = torchvision_resnet18_state_dict()
    state["conv1.weight"] = torch.zeros(64, 1, 7, 7)
    save_file(state, str(tmp_path / "shape.safetensors"))
    with pytest.raises(AssetError, match=r"conv1\.weight"):
        load_torchvision_weights(ResNet18Backbone(), tmp_path / "shape.safetensors")
    with pytest.raises(AssetError, match="not found"):
        load_torchvision_weights(ResNet18Backbone(), tmp_path / "absent.pth")


def test_pickled_code_is_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    path = tmp_path / "evil.pth"
    torch.save({"conv1.weight": Evil()}, path)
    with pytest.raises(AssetError, match="cannot read"):
        load_torchvision_weights(ResNet18Backbone(), path)
