"""ResNet-18 visual backbone written in the project (no torchvision here), with frozen batch norm.

Parameter names follow torchvision's `resnet18` exactly (`conv1`, `bn1`, `layer1.0.conv1`, ...,
`layer2.0.downsample.0`), so ImageNet weights saved from torchvision load by name. Batch norm is
frozen as in ACT: with batch 16 and highly correlated frames, batch statistics would be noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn

from humdex.errors import AssetError

#: Channels of the last feature map (layer4).
RESNET18_CHANNELS = 512
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class FrozenBatchNorm2d(nn.Module):
    """Batch norm with fixed statistics and affine terms (buffers, never trained)."""

    weight: torch.Tensor
    bias: torch.Tensor
    running_mean: torch.Tensor
    running_var: torch.Tensor

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.eps = eps
        self.register_buffer("weight", torch.ones(channels))
        self.register_buffer("bias", torch.zeros(channels))
        self.register_buffer("running_mean", torch.zeros(channels))
        self.register_buffer("running_var", torch.ones(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        scale = self.weight * (self.running_var + self.eps).rsqrt()
        shift = self.bias - self.running_mean * scale
        return x * scale.view(1, -1, 1, 1) + shift.view(1, -1, 1, 1)


class BasicBlock(nn.Module):
    """ResNet basic block: two 3x3 convolutions and a residual (projected when shapes change)."""

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1, dilation: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(
            in_ch, out_ch, 3, stride, padding=dilation, dilation=dilation, bias=False
        )
        self.bn1 = FrozenBatchNorm2d(out_ch)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(
            out_ch, out_ch, 3, 1, padding=dilation, dilation=dilation, bias=False
        )
        self.bn2 = FrozenBatchNorm2d(out_ch)
        self.downsample: nn.Module | None = None
        if stride != 1 or in_ch != out_ch:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, 1, stride, bias=False), FrozenBatchNorm2d(out_ch)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet18Backbone(nn.Module):
    """ResNet-18 up to layer4: (B, 3, H, W) float (ImageNet-normalised) -> (B, 512, H/32, W/32)."""

    def __init__(self, replace_final_stride_with_dilation: bool = False):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = FrozenBatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = self._stage(64, 64, 1)
        self.layer2 = self._stage(64, 128, 2)
        self.layer3 = self._stage(128, 256, 2)
        dil = replace_final_stride_with_dilation
        self.layer4 = self._stage(256, 512, 1 if dil else 2, dilation=2 if dil else 1)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    @staticmethod
    def _stage(in_ch: int, out_ch: int, stride: int, dilation: int = 1) -> nn.Sequential:
        return nn.Sequential(
            BasicBlock(in_ch, out_ch, stride, dilation), BasicBlock(out_ch, out_ch, 1, dilation)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        return self.layer4(self.layer3(self.layer2(self.layer1(x))))


@dataclass
class WeightLoadReport:
    """What loading a torchvision-format file did: keys loaded, missing, unexpected, ignored."""

    path: str
    loaded: int
    missing: list[str] = field(default_factory=list)
    unexpected: list[str] = field(default_factory=list)
    #: torchvision keys the backbone has no use for: the classifier and BN step counters.
    ignored: list[str] = field(default_factory=list)

    def summary(self) -> str:
        text = f"{self.path}: loaded {self.loaded} tensors"
        if self.ignored:
            text += f", ignored {len(self.ignored)} (classifier head, BN counters)"
        if self.missing:
            text += f", MISSING {len(self.missing)}: {', '.join(self.missing[:5])}"
        if self.unexpected:
            text += f", UNEXPECTED {len(self.unexpected)}: {', '.join(self.unexpected[:5])}"
        return text


def read_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """A state_dict from safetensors or a torch file (read with weights_only=True: never unpickle)."""
    path = Path(path)
    if not path.is_file():
        raise AssetError(f"backbone weights not found: {path}")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path))
        else:
            state = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt file, pickle with code, wrong format
        raise AssetError(f"cannot read backbone weights {path}: {exc}".splitlines()[0]) from exc
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise AssetError(f"{path}: expected a state_dict of tensors (torchvision resnet18 format)")
    return state


def load_torchvision_weights(
    backbone: ResNet18Backbone, path: str | Path, strict: bool = True
) -> WeightLoadReport:
    """Load torchvision `resnet18` weights into `backbone`, reporting missing/unexpected keys.

    With `strict`, any missing or unexpected key (beyond the classifier head) or a shape mismatch
    is an AssetError naming them, since a half-loaded backbone silently trains worse.
    """
    state = read_state_dict(path)
    prefixes = ("module.", "backbone.", "model.")
    state = {
        next((k[len(p) :] for p in prefixes if k.startswith(p)), k): v for k, v in state.items()
    }
    own = backbone.state_dict()
    report = WeightLoadReport(path=str(path), loaded=0)
    usable: dict[str, torch.Tensor] = {}
    for key, value in state.items():
        if key.startswith("fc.") or key.endswith("num_batches_tracked"):
            report.ignored.append(key)
        elif key not in own:
            report.unexpected.append(key)
        elif tuple(own[key].shape) != tuple(value.shape):
            raise AssetError(
                f"{path}: {key} has shape {tuple(value.shape)}, the backbone "
                f"expects {tuple(own[key].shape)} (is this a resnet18?)"
            )
        else:
            usable[key] = value
    report.missing = sorted(set(own) - set(usable))
    if strict and (report.missing or report.unexpected):
        raise AssetError(f"backbone weights do not match resnet18: {report.summary()}")
    if not usable:
        raise AssetError(f"{path}: no resnet18 tensors found")
    backbone.load_state_dict(usable, strict=False)
    report.loaded = len(usable)
    return report
