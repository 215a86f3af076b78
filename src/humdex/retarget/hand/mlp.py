"""The learned hand retargeter: a finger-wise MLP from wrist-frame fingertips to 20 Wuji joints.

The network is the HumDex paper's: for each finger, Input(3) -> FC(128) -> LeakyReLU -> BN -> FC(128) ->
LeakyReLU -> BN -> FC(4) -> Tanh; the five outputs are concatenated to 20 and mapped from [-1, 1]
onto the joint limits, so a command can never leave them. Inputs are standardised per finger with
the training set's mean and standard deviation (stored with the weights).

Training (`train`) uses torch; torch is imported only there and in `torch_model`, so teleoperation
needs NumPy only. `MLPRetargeter` runs the trained network in NumPy with batch norm and the input
standardisation folded into the linear layers and every buffer preallocated, because the
teleoperation loop calls it once per hand per frame (target <= 10 us).

File format: one safetensors file holding the five finger networks' tensors (`thumb.0.weight`, ...)
and, in its metadata under "config", the JSON of `MLPConfig`; a copy of that JSON is written next to
it (`<name>.json`) for people to read. The loader reads only the safetensors file.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from humdex.errors import AssetError, HumdexError
from humdex.retarget.hand.base import HandRetargeter, HandRetargetError

FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")
HIDDEN = 128
NEGATIVE_SLOPE = 0.01  # torch's LeakyReLU default
BN_EPS = 1e-5
PINCH_GAP = 0.03  # m: frames with a human thumb-finger gap under this may be weighted up
FORMAT = "humdex-wuji-fingerwise-mlp/1"


@dataclass
class MLPConfig:
    """Everything besides the weights that a run needs to use the network correctly."""

    side: str
    joint_lower: list[float]
    joint_upper: list[float]
    input_mean: list[list[float]] = field(default_factory=lambda: [[0.0] * 3] * 5)
    input_std: list[list[float]] = field(default_factory=lambda: [[1.0] * 3] * 5)
    wrist_frame: str = "humdex.retarget.hand.keypoints: +z to the fingers, +y to the thumb (right)"
    hidden: int = HIDDEN
    negative_slope: float = NEGATIVE_SLOPE
    format: str = FORMAT
    training: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> MLPConfig:
        data = json.loads(text)
        if data.get("format") != FORMAT:
            raise AssetError(f"not a humdex finger-wise MLP (format {data.get('format')!r})")
        return cls(**data)


# --- torch model and training ----------------------------------------------------------------


def torch_model(config: MLPConfig):
    """The torch network: a ModuleDict of five finger networks (imports torch)."""
    import torch.nn as nn

    def finger():
        return nn.Sequential(
            nn.Linear(3, config.hidden),
            nn.LeakyReLU(config.negative_slope),
            nn.BatchNorm1d(config.hidden),
            nn.Linear(config.hidden, config.hidden),
            nn.LeakyReLU(config.negative_slope),
            nn.BatchNorm1d(config.hidden),
            nn.Linear(config.hidden, 4),
            nn.Tanh(),
        )

    return nn.ModuleDict({name: finger() for name in FINGER_NAMES})


def torch_forward(model, fingertips, config: MLPConfig):
    """Joint angles (B, 20) from fingertips (B, 5, 3) with the torch network."""
    import torch

    mean = torch.as_tensor(config.input_mean, dtype=fingertips.dtype)
    std = torch.as_tensor(config.input_std, dtype=fingertips.dtype)
    x = (fingertips - mean) / std
    y = torch.cat([model[name](x[:, f]) for f, name in enumerate(FINGER_NAMES)], dim=1)
    lower = torch.as_tensor(config.joint_lower, dtype=y.dtype)
    upper = torch.as_tensor(config.joint_upper, dtype=y.dtype)
    return lower + (y + 1.0) * 0.5 * (upper - lower)


class TorchFingertips:
    """Differentiable Wuji fingertips in torch (palm frame), for a loss measured at the tips.

    Same kinematic table as `humdex.retarget.hand.kinematics`: each joint is a fixed transform
    from its parent followed by a turn about +-y.
    """

    def __init__(self, side: str):
        import torch

        from humdex.assets.wuji import WUJI_TABLE
        from humdex.geometry import rpy_matrix

        table = WUJI_TABLE[side]
        self.fixed = torch.tensor(
            np.array([[rpy_matrix(j.rpy) for j in f[:4]] for f in table]), dtype=torch.float32
        )
        self.offset = torch.tensor(
            np.array([[j.xyz for j in f[:4]] for f in table]), dtype=torch.float32
        )
        self.sign = torch.tensor(
            np.array([[j.axis_sign for j in f[:4]] for f in table]), dtype=torch.float32
        )
        self.tip = torch.tensor(np.array([f[4].xyz for f in table]), dtype=torch.float32)

    def __call__(self, q):
        """Fingertips (B, 5, 3) for joints q (B, 20)."""
        import torch

        angles = q.reshape(-1, 5, 4) * self.sign
        rot = torch.eye(3).expand(len(q), 5, 3, 3)
        pos = torch.zeros(len(q), 5, 3)
        for k in range(4):
            pos = pos + (rot @ self.offset[:, k, :, None])[..., 0]
            c, s = torch.cos(angles[..., k]), torch.sin(angles[..., k])
            zero, one = torch.zeros_like(c), torch.ones_like(c)
            turn = torch.stack([c, zero, s, zero, one, zero, -s, zero, c], dim=-1).reshape(
                -1, 5, 3, 3
            )
            rot = rot @ self.fixed[:, k] @ turn
        return pos + (rot @ self.tip[:, :, None])[..., 0]


@dataclass
class TrainResult:
    model: Any
    config: MLPConfig
    history: list[dict[str, float]]
    seconds: float


def train(
    fingertips: np.ndarray,
    qpos: np.ndarray,
    side: str,
    joint_lower: np.ndarray,
    joint_upper: np.ndarray,
    *,
    epochs: int = 300,
    lr: float = 1e-4,
    batch_size: int = 2048,
    val_fraction: float = 0.1,
    patience: int = 20,
    seed: int = 0,
    pinch_weight: float = 1.0,
    tip_weight: float = 0.0,
    progress: bool = True,
) -> TrainResult:
    """Fit the finger-wise MLP to (fingertips (N, 5, 3), qpos (N, 20)) pairs.

    MSE on joint angles, AdamW (betas 0.9/0.999), early stopping when the validation loss has not
    improved for `patience` epochs; the best validation weights are kept. `pinch_weight` > 1
    weighs the squared errors of frames where a human thumb-finger gap is under 3 cm that much
    more (1 = the HumDex paper's plain MSE): a pinch needs both tips right to the millimetre.
    `tip_weight` > 0 adds tip_weight * MSE of the predicted vs the labelled fingertips and thumb-
    finger gaps (in cm, through differentiable kinematics): where the optimizer's labels jump
    between two joint solutions of nearly the same tip, a joint-only MSE learns their average,
    which reaches neither; the tip term prefers outputs that land where the label lands.
    """
    import torch
    from tqdm import tqdm

    fingertips = np.asarray(fingertips, dtype=np.float32)
    qpos = np.asarray(qpos, dtype=np.float32)
    if (
        fingertips.ndim != 3
        or fingertips.shape[1:] != (5, 3)
        or qpos.shape != (len(fingertips), 20)
    ):
        raise HumdexError(
            f"training pairs must be fingertips (N, 5, 3) and qpos (N, 20); "
            f"got {fingertips.shape} and {qpos.shape}"
        )
    if not (np.isfinite(fingertips).all() and np.isfinite(qpos).all()):
        raise HumdexError("training pairs contain NaN or infinite values")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(fingertips))
    n_val = max(1, round(val_fraction * len(order))) if len(order) > 1 else 0
    val_idx, train_idx = order[:n_val], order[n_val:]
    if len(train_idx) < 2:
        raise HumdexError(f"need at least 3 training pairs, got {len(fingertips)}")
    mean = fingertips[train_idx].mean(axis=0)
    std = fingertips[train_idx].std(axis=0) + 1e-6
    gaps = np.linalg.norm(fingertips[:, 1:] - fingertips[:, :1], axis=-1).min(axis=1)
    weights = np.where(gaps < PINCH_GAP, pinch_weight, 1.0).astype(np.float32)
    weights /= weights.mean()
    config = MLPConfig(
        side=side,
        joint_lower=[float(v) for v in joint_lower],
        joint_upper=[float(v) for v in joint_upper],
        input_mean=mean.tolist(),
        input_std=std.tolist(),
        training={
            "epochs_max": epochs,
            "lr": lr,
            "batch_size": batch_size,
            "pairs": len(fingertips),
            "val_fraction": val_fraction,
            "patience": patience,
            "seed": seed,
            "pinch_weight": pinch_weight,
            "tip_weight": tip_weight,
        },
    )
    model = torch_model(config)
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr, betas=(0.9, 0.999))
    x_train, y_train = torch.from_numpy(fingertips[train_idx]), torch.from_numpy(qpos[train_idx])
    x_val, y_val = torch.from_numpy(fingertips[val_idx]), torch.from_numpy(qpos[val_idx])
    w_train, w_val = torch.from_numpy(weights[train_idx]), torch.from_numpy(weights[val_idx])
    tips_of = TorchFingertips(side) if tip_weight > 0 else None

    def loss_fn(pred, target, weight):
        per_frame = ((pred - target) ** 2).mean(dim=1)
        if tips_of is not None:
            tp, tt = tips_of(pred) * 100.0, tips_of(target) * 100.0  # cm
            gaps = (tp[:, 1:] - tp[:, :1]) - (tt[:, 1:] - tt[:, :1])
            per_frame = per_frame + tip_weight * (
                ((tp - tt) ** 2).mean(dim=(1, 2)) + (gaps**2).mean(dim=(1, 2))
            )
        return (per_frame * weight).mean()

    history: list[dict[str, float]] = []
    best: tuple[float, dict[str, torch.Tensor] | None, int] = (float("inf"), None, -1)
    start = time.perf_counter()
    bar = tqdm(range(epochs), desc="train hand MLP", unit="epoch", disable=not progress)
    for epoch in bar:
        model.train()
        perm = torch.randperm(len(x_train))
        total = 0.0
        for i in range(0, len(perm), batch_size):
            idx = perm[i : i + batch_size]
            if len(idx) < 2:  # batch norm needs two samples
                continue
            loss = loss_fn(torch_forward(model, x_train[idx], config), y_train[idx], w_train[idx])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += float(loss.detach()) * len(idx)
        model.eval()
        with torch.no_grad():
            if n_val:
                pred = torch_forward(model, x_val, config)
                val = float(loss_fn(pred, y_val, w_val))
                val_joint = float(((pred - y_val) ** 2).mean())
            else:
                val, val_joint = total, float("nan")
        history.append(
            {
                "epoch": epoch,
                "train_mse": total / len(x_train),
                "val_mse": val,
                "val_joint_mse": val_joint,
            }
        )
        bar.set_postfix(train=f"{total / len(x_train):.2e}", val=f"{val:.2e}")
        if val < best[0]:
            best = (val, {k: v.clone() for k, v in model.state_dict().items()}, epoch)
        elif epoch - best[2] >= patience:
            break
    bar.close()
    model.load_state_dict(best[1])
    model.eval()
    seconds = time.perf_counter() - start
    config.training.update(
        {
            "epochs_run": len(history),
            "best_epoch": best[2],
            "best_val_loss": best[0],
            "best_val_joint_rmse_rad": history[best[2]]["val_joint_mse"] ** 0.5,
            "seconds": seconds,
        }
    )
    return TrainResult(model, config, history, seconds)


def save(model, config: MLPConfig, path: str | Path) -> Path:
    """Write the weights (safetensors, config in its metadata) and a readable JSON copy beside it."""
    from safetensors.torch import save_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    save_file(tensors, str(path), metadata={"config": config.to_json()})
    path.with_suffix(".json").write_text(json.dumps(asdict(config), indent=2) + "\n")
    return path


def load_torch(path: str | Path):
    """(torch model in eval mode, config) from a saved file."""
    import torch

    tensors, config = load_tensors(path)
    model = torch_model(config)
    model.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in tensors.items()})
    model.eval()
    return model, config


# --- NumPy run time ---------------------------------------------------------------------------


def load_tensors(path: str | Path) -> tuple[dict[str, np.ndarray], MLPConfig]:
    """The raw tensors and the config of a saved model, without torch."""
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    if not path.is_file():
        raise AssetError(f"hand model not found: {path} (train one with `humdex hand train`)")
    try:
        with safe_open(str(path), framework="np") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 - safe_open is not iterable
    except (SafetensorError, OSError, ValueError) as exc:
        raise AssetError(f"{path}: not a readable safetensors file: {exc}") from exc
    if "config" not in meta:
        raise AssetError(f"{path}: safetensors file without a humdex hand MLP config")
    return tensors, MLPConfig.from_json(meta["config"])


def _fold(
    tensors: dict[str, np.ndarray], name: str, config: MLPConfig
) -> list[tuple[np.ndarray, np.ndarray]]:
    """One finger's three affine layers (W, b) in float64 with standardisation and BN folded in.

    BN follows the LeakyReLU, so each BN is an affine map on the next layer's input:
    W (a h + c) + b = (W a) h + (W c + b).
    """
    t = {
        k[len(name) + 1 :]: v.astype(np.float64)
        for k, v in tensors.items()
        if k.startswith(name + ".")
    }
    f = FINGER_NAMES.index(name)
    mean, std = np.asarray(config.input_mean[f]), np.asarray(config.input_std[f])
    w1 = t["0.weight"] / std
    b1 = t["0.bias"] - w1 @ mean
    layers = [(w1, b1)]
    for bn, lin in (("2", "3"), ("5", "6")):
        scale = t[f"{bn}.weight"] / np.sqrt(t[f"{bn}.running_var"] + BN_EPS)
        shift = t[f"{bn}.bias"] - t[f"{bn}.running_mean"] * scale
        w, b = t[f"{lin}.weight"], t[f"{lin}.bias"]
        layers.append((w * scale, b + w @ shift))
    return layers


# Module-level names for the per-frame calls: each `np.` attribute lookup costs ~40 ns, 4% here.
_dot, _matmul, _multiply, _maximum, _minimum, _tanh = (
    np.dot,
    np.matmul,
    np.multiply,
    np.maximum,
    np.minimum,
    np.tanh,
)


def _aligned(values: np.ndarray, dtype, alignment: int = 64) -> np.ndarray:
    """A C-contiguous copy of `values` whose data starts on an `alignment`-byte boundary."""
    dtype = np.dtype(dtype)
    raw = np.empty(values.size * dtype.itemsize + alignment, np.uint8)
    start = -raw.ctypes.data % alignment
    out = raw[start : start + values.size * dtype.itemsize].view(dtype).reshape(values.shape)
    out[...] = values
    return out


class MLPRetargeter(HandRetargeter):
    """NumPy inference of a saved finger-wise MLP: fingertips (5, 3) -> 20 joint angles.

    `infer` is the bare network; calling the object (the teleop entry) also rejects non-finite or
    misshapen input and clips to the joint limits (float32 rounding of tanh(.) = 1 could otherwise
    overshoot a limit by 1e-7). It keeps no state between frames.

    The five finger networks are stacked so that one frame costs ten NumPy calls after copying
    the input in, no allocation but the result, and no bias additions: constant units carry the
    biases. Layer 1 is one (16, 5 x 129) matrix acting on [fingertips (15), 1]; per finger it
    yields the 128 hidden units plus a unit fixed at 1 (zero weights, bias 1; LeakyReLU(1) = 1).
    Layer 2 is one batched (5, 1, 129) x (5, 129, 128) product whose last input row is the bias;
    layer 3 one (20, 5 x 128 + 1) block matrix acting on [hidden (640), 1], bias in the last
    column. Measured on the dev machine: OpenBLAS's small kernels run ~25% slower on operands
    that are not 32-byte aligned or whose rows are not (a 129-wide output), so every array here
    is 64-byte aligned and every output row 128 wide; row vector times matrix for layers 1-2 and
    matrix times vector for layer 3 are the orders with the fewest instructions (callgrind).
    """

    def __init__(self, tensors: dict[str, np.ndarray], config: MLPConfig, dtype=np.float32):
        self.config = config
        self.side = config.side
        self.lower = np.asarray(config.joint_lower, dtype=np.float64)
        self.upper = np.asarray(config.joint_upper, dtype=np.float64)
        if self.lower.shape != (20,) or self.upper.shape != (20,):
            raise AssetError("hand MLP config: joint limits must have 20 values")
        self.joint_limits = (self.lower, self.upper)
        h = config.hidden
        u = h + 1  # layer-1 units per finger: the hidden ones and the constant one
        layers = [_fold(tensors, name, config) for name in FINGER_NAMES]
        self._layers64 = layers
        w1t = np.zeros((16, 5 * u))
        w2 = np.zeros((5, u, h))
        w3 = np.zeros((20, 5 * h + 1))
        for f, ((a1, c1), (a2, c2), (a3, c3)) in enumerate(layers):
            w1t[3 * f : 3 * f + 3, f * u : f * u + h] = a1.T
            w1t[15, f * u : f * u + h] = c1
            w1t[15, f * u + h] = 1.0
            w2[f, :h] = a2.T
            w2[f, h] = c2
            w3[4 * f : 4 * f + 4, f * h : (f + 1) * h] = a3
            w3[4 * f : 4 * f + 4, 5 * h] = c3
        self._w1t, self._w2, self._w3 = (_aligned(w, dtype) for w in (w1t, w2, w3))
        # Preallocated, contiguous buffers and views made once: inside the call, allocating,
        # slicing or writing through strides would cost as much as the arithmetic.
        self._x = _aligned(np.ones(16), dtype)  # [fingertips, 1]
        self._x_tips = self._x[:15].reshape(
            5, 3
        )  # a view: assigning (5, 3) into it is the cheapest copy
        self._a1, self._s1, self._h1 = (_aligned(np.zeros((5, 1, u)), dtype) for _ in range(3))
        self._a1_flat, self._s1_flat, self._h1_flat = (
            b.reshape(-1) for b in (self._a1, self._s1, self._h1)
        )
        self._a2, self._s2 = (_aligned(np.zeros((5, 1, h)), dtype) for _ in range(2))
        self._h2_flat = _aligned(np.ones(5 * h + 1), dtype)  # [hidden, 1]
        self._h2 = self._h2_flat[: 5 * h].reshape(5, 1, h)
        self._y = _aligned(np.zeros(20), dtype)
        self._slope1 = _aligned(np.full(5 * u, config.negative_slope), dtype)
        self._slope2 = _aligned(np.full((5, 1, h), config.negative_slope), dtype)
        self._half = _aligned((self.upper - self.lower) / 2, dtype)
        self._mid = (self.upper + self.lower) / 2  # float64: the result is float64

    @classmethod
    def from_file(cls, path: str | Path, dtype=np.float32) -> MLPRetargeter:
        tensors, config = load_tensors(path)
        return cls(tensors, config, dtype)

    def __call__(self, fingertips) -> np.ndarray:
        """Checked joint targets (20,) for fingertips (5, 3): finite, within the joint limits."""
        tips = np.asarray(fingertips, dtype=float)
        if tips.shape != (5, 3):
            raise HandRetargetError(
                f"fingertips must have shape (5, 3) (thumb first, metres), got {tips.shape}"
            )
        q = self.infer(tips)
        if not math.isfinite(self._x.sum()):  # NaN/inf in, or tanh would hide an infinity
            raise HandRetargetError("fingertips contain NaN or infinite values")
        # two in-place bounds: about half the cost of np.clip on 20 values
        return _minimum(_maximum(q, self.lower, out=q), self.upper, out=q)

    def retarget(self, fingertips: np.ndarray) -> np.ndarray:
        return self.infer(fingertips)

    def infer(self, fingertips: np.ndarray) -> np.ndarray:
        """The bare network: 20 joint angles for fingertips (5, 3) in the wrist frame (metres)."""
        self._x_tips[...] = fingertips
        a1, s1, a2, s2, y = self._a1_flat, self._s1_flat, self._a2, self._s2, self._y
        _dot(self._x, self._w1t, out=a1)
        _multiply(a1, self._slope1, out=s1)
        _maximum(a1, s1, out=self._h1_flat)  # LeakyReLU as max(a, slope * a)
        _matmul(self._h1, self._w2, out=a2)
        _multiply(a2, self._slope2, out=s2)
        _maximum(a2, s2, out=self._h2)
        _dot(self._w3, self._h2_flat, out=y)
        _tanh(y, out=y)
        _multiply(y, self._half, out=y)
        return y + self._mid

    def batch(self, fingertips: np.ndarray) -> np.ndarray:
        """Joint angles (N, 20) for many frames (N, 5, 3), in float64."""
        x = np.asarray(fingertips, dtype=np.float64)
        out = np.empty((len(x), 20))
        for f, ((a1, c1), (a2, c2), (a3, c3)) in enumerate(self._layers64):
            h = x[:, f] @ a1.T + c1
            h = np.maximum(h, self.config.negative_slope * h)
            h = h @ a2.T + c2
            h = np.maximum(h, self.config.negative_slope * h)
            out[:, 4 * f : 4 * f + 4] = np.tanh(h @ a3.T + c3)
        return (self.lower + self.upper) / 2 + out * (self.upper - self.lower) / 2


class PinchRefinedMLP(HandRetargeter):
    """The MLP, plus the pinch closure (`humdex.retarget.hand.pinch`) while the human pinches.

    Why: the finger-wise networks each miss their tip by a few millimetres, independently, so a
    thumb-finger contact (which needs the gap right to ~5 mm) mostly fails: a network that sees
    one fingertip cannot know where the thumb is. When a human thumb-finger gap is under the
    optimizer's `pinch_start` (3 cm), a few Gauss-Newton steps on the gaps alone, from the MLP's
    joints, close them; other frames are the bare MLP. Cost on pinch frames: ~0.1 ms per pinching
    hand on the 2-core dev machine (bench/hand_retarget.py), against ~0.01 ms for the network.
    """

    def __init__(self, net: MLPRetargeter, iterations: int = 3):
        from humdex.retarget.hand.pinch import PinchCloser

        self.net = net
        self.side = net.side
        self.joint_limits = net.joint_limits
        self.closer = PinchCloser(net.side, iterations=iterations)

    def pinching(self, fingertips: np.ndarray) -> bool:
        return self.closer.pinching(fingertips)

    def retarget(self, fingertips: np.ndarray) -> np.ndarray:
        q = self.net.infer(fingertips)
        if self.closer.pinching(fingertips):
            q = self.closer.close(q, fingertips)
        return q
