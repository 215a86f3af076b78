"""The finger-wise MLP: the seed's architecture, training, NumPy inference equal to torch, files."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from humdex.errors import AssetError, HumdexError  # noqa: E402
from humdex.retarget.hand import mlp  # noqa: E402

torch.set_num_threads(1)
LOWER = np.linspace(-0.4, 0.0, 20)
UPPER = np.linspace(0.9, 1.6, 20)


def _pairs(n, seed=0):
    """A smooth, learnable map from fingertip-like inputs to joints inside the limits."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 0.03, (n, 5, 3)) + np.array([0.02, 0.0, 0.12])
    mix = rng.normal(0.0, 1.0, (5, 3, 4))
    y = np.tanh(np.einsum("nfi,fij->nfj", (x - [0.02, 0.0, 0.12]) / 0.03, mix) * 0.5).reshape(n, 20)
    return x.astype(np.float32), (LOWER + (y * 0.9 + 1) / 2 * (UPPER - LOWER)).astype(np.float32)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    x, y = _pairs(1500)
    result = mlp.train(
        x,
        y,
        "right",
        LOWER,
        UPPER,
        epochs=25,
        lr=3e-3,
        batch_size=256,
        patience=100,
        progress=False,
    )
    path = mlp.save(result.model, result.config, tmp_path_factory.mktemp("m") / "hand.safetensors")
    return result, path


def test_network_is_the_seeds_fingerwise_architecture():
    config = mlp.MLPConfig("right", LOWER.tolist(), UPPER.tolist())
    model = mlp.torch_model(config)
    assert list(model.keys()) == list(mlp.FINGER_NAMES)
    kinds = [type(m).__name__ for m in model["index"]]
    assert kinds == [
        "Linear",
        "LeakyReLU",
        "BatchNorm1d",
        "Linear",
        "LeakyReLU",
        "BatchNorm1d",
        "Linear",
        "Tanh",
    ]
    shapes = [(m.in_features, m.out_features) for m in model["thumb"] if hasattr(m, "in_features")]
    assert shapes == [(3, 128), (128, 128), (128, 4)]
    model.eval()
    with torch.no_grad():
        q = mlp.torch_forward(model, torch.randn(7, 5, 3), config).numpy()
    assert q.shape == (7, 20)
    assert (q >= LOWER - 1e-6).all() and (q <= UPPER + 1e-6).all()


def test_training_reduces_the_loss(trained):
    result, _ = trained
    history = result.history
    assert history[-1]["train_mse"] < 0.3 * history[0]["train_mse"]
    assert result.config.training["best_val_loss"] < 0.3 * history[0]["val_mse"]
    assert result.config.training["best_val_joint_rmse_rad"] ** 2 == pytest.approx(
        min(h["val_joint_mse"] for h in history)
    )


def test_numpy_inference_equals_torch(trained):
    result, path = trained
    x, _ = _pairs(300, seed=5)
    with torch.no_grad():
        expected = mlp.torch_forward(result.model, torch.from_numpy(x), result.config).numpy()
    net = mlp.MLPRetargeter.from_file(path)
    single = np.stack([net.infer(f.astype(np.float64)) for f in x])
    np.testing.assert_allclose(np.stack([net(f) for f in x]), expected, atol=1e-5)
    np.testing.assert_allclose(single, expected, atol=1e-5)
    np.testing.assert_allclose(net.batch(x), expected, atol=1e-5)
    first = net(x[0])
    net(x[1])
    assert not np.shares_memory(first, net(x[2])), (
        "a result must not be overwritten by the next call"
    )


def test_safetensors_round_trip_keeps_weights_and_config(trained):
    result, path = trained
    model, config = mlp.load_torch(path)
    for key, value in result.model.state_dict().items():
        assert torch.equal(model.state_dict()[key], value), key
    assert config.side == "right"
    np.testing.assert_allclose(config.joint_lower, LOWER)
    assert config.input_std == result.config.input_std
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["side"] == "right" and "wrist_frame" in sidecar


def test_bad_model_files_are_clear_errors(tmp_path):
    with pytest.raises(AssetError, match="not found"):
        mlp.MLPRetargeter.from_file(tmp_path / "missing.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a safetensors file")
    with pytest.raises(AssetError, match="safetensors"):
        mlp.MLPRetargeter.from_file(junk)
    from safetensors.numpy import save_file

    bare = tmp_path / "bare.safetensors"
    save_file({"w": np.zeros(3, np.float32)}, str(bare))
    with pytest.raises(AssetError, match="config"):
        mlp.MLPRetargeter.from_file(bare)


def test_bad_training_pairs_are_clear_errors():
    x, y = _pairs(10)
    with pytest.raises(HumdexError, match="fingertips"):
        mlp.train(x[:, :4], y, "right", LOWER, UPPER, progress=False)
    y[3, 2] = np.nan
    with pytest.raises(HumdexError, match="NaN"):
        mlp.train(x, y, "right", LOWER, UPPER, progress=False)


@pytest.mark.parametrize("side", ["left", "right"])
def test_torch_fingertips_match_the_numpy_kinematics(side):
    from humdex.retarget.hand.kinematics import WujiHandKinematics

    kin = WujiHandKinematics(side)
    q = np.random.default_rng(3).uniform(*kin.joint_limits, size=(64, 20))
    tips = mlp.TorchFingertips(side)(torch.tensor(q, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(tips, kin.fingertips(q), atol=1e-6)


def test_tip_weighted_training_also_learns():
    from humdex.retarget.hand.kinematics import WujiHandKinematics

    lower, upper = WujiHandKinematics("right").joint_limits
    x, _ = _pairs(600, seed=2)
    y = lower + (np.tanh(x.reshape(-1, 15)[:, :1] * 10) + 1) / 2 * (
        upper - lower
    )  # in the real limits
    result = mlp.train(
        x,
        y.astype(np.float32),
        "right",
        lower,
        upper,
        epochs=15,
        lr=3e-3,
        batch_size=128,
        tip_weight=0.5,
        patience=100,
        progress=False,
    )
    assert result.config.training["tip_weight"] == 0.5
    assert result.history[-1]["train_mse"] < 0.5 * result.history[0]["train_mse"]
