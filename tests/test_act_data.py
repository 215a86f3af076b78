"""ACT data pipeline on the project's LeRobot v3 export: reading, the human-data state shift,
chunks with padding masks, the split by episode, and normalisation per embodiment."""

import numpy as np
import pytest
import torch

from helpers import synthetic_episodes, write_recording
from humdex.errors import HumdexError
from humdex.policy.act.data import (
    ChunkDataset,
    Episode,
    load_lerobot_dataset,
    split_by_episode,
)
from humdex.policy.act.normalization import Normalizer, compute_stats
from humdex.record.human import state_from_action
from humdex.record.lerobot import export_lerobot

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def source():
    return synthetic_episodes(3, 12, image_size=(48, 64), seed=5)


def _export(tmp_path, episodes, human=False):
    rec = write_recording(episodes, tmp_path / "rec", human=human)
    out = tmp_path / "ds"
    export_lerobot(rec, out, human=human, progress=False, log=lambda m: None)
    return out


def test_reads_the_export_with_frames_at_training_resolution(tmp_path, source):
    root = _export(tmp_path, source)
    loaded = load_lerobot_dataset(root, image_size=(24, 32))
    assert loaded.embodiment == "robot" and len(loaded.episodes) == 3
    for got, want in zip(loaded.episodes, source, strict=True):
        np.testing.assert_allclose(got.states, want.states, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(got.actions, want.actions, rtol=1e-6, atol=1e-6)
        assert got.frames.dtype == np.uint8 and got.frames.shape == (12, 24, 32, 3)
        small = want.frames.reshape(12, 24, 2, 32, 2, 3).mean(axis=(2, 4))
        assert np.abs(got.frames.astype(float) - small).mean() < 12  # JPEG + H.264 + resize
    cached = load_lerobot_dataset(root, image_size=(24, 32), cache_dir=tmp_path / "cache")
    assert np.array_equal(cached.episodes[1].frames, loaded.episodes[1].frames)
    assert load_lerobot_dataset(root, image_size=None).episodes[0].frames is None
    with pytest.raises(
        HumdexError, match="dataset folder not found"
    ):  # not "not a LeRobot dataset"
        load_lerobot_dataset(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(HumdexError, match="not a LeRobot dataset"):
        load_lerobot_dataset(tmp_path / "empty")


def test_human_data_state_is_the_previous_action(tmp_path, source):
    root = _export(tmp_path, source, human=True)
    loaded = load_lerobot_dataset(root, image_size=None)
    assert loaded.embodiment == "human"
    for got, want in zip(loaded.episodes, source, strict=True):
        assert got.embodiment == "human" and len(got) == len(want) - 1  # first frame dropped
        np.testing.assert_allclose(got.actions, want.actions[1:], rtol=1e-6)
        np.testing.assert_allclose(got.states, state_from_action(want.actions[:-1]), rtol=1e-6)
        # roll, pitch and the joints of the state come from the body command at t-1
        np.testing.assert_allclose(got.states[5, 2:31], want.actions[5, 6:35], rtol=1e-6)


def test_chunks_pad_past_the_episode_end(source):
    ds = ChunkDataset(source, chunk_size=5, embodiments=["robot"])
    assert len(ds) == 36
    item = ds[12 + 9]  # episode 1, frame 9 of 12
    assert item["image"].shape == (3, 48, 64) and item["image"].dtype == torch.uint8
    assert item["action_is_pad"].tolist() == [False, False, False, True, True]
    np.testing.assert_array_equal(item["action"][:3].numpy(), source[1].actions[9:12])
    np.testing.assert_array_equal(item["state"].numpy(), source[1].states[9])
    first = ds[0]
    assert not first["action_is_pad"].any() and first["embodiment"].item() == 0


def test_split_is_by_episode_and_per_embodiment():
    robot = synthetic_episodes(5, 4, image_size=None)
    human = synthetic_episodes(3, 4, image_size=None, embodiment="human")
    train, val = split_by_episode(robot + human, val_fraction=0.3, seed=1)
    assert {id(e) for e in train}.isdisjoint({id(e) for e in val})
    assert len(train) + len(val) == 8
    assert {e.embodiment for e in val} == {"robot", "human"}
    assert split_by_episode(robot[:1])[1] == []


def test_state_noise_and_dropout_are_opt_in():
    eps = synthetic_episodes(1, 8, image_size=None, embodiment="human")
    stats = {"human": compute_stats(eps[0].states, eps[0].actions)}
    plain = ChunkDataset(eps, 4, ["human"], use_images=False)
    assert np.array_equal(plain[3]["state"].numpy(), eps[0].states[3])
    noisy = ChunkDataset(eps, 4, ["human"], use_images=False, state_noise_std=0.5, stats=stats)
    assert not np.allclose(noisy[3]["state"].numpy(), eps[0].states[3])
    dropped = ChunkDataset(eps, 4, ["human"], use_images=False, state_dropout=1.0, stats=stats)
    np.testing.assert_allclose(dropped[3]["state"].numpy(), stats["human"].state_mean, rtol=1e-6)


def test_normalisation_uses_each_samples_embodiment():
    rng = np.random.default_rng(0)
    human = compute_stats(rng.normal(5, 2, (400, 3)), rng.normal(-1, 3, (400, 2)), source="h")
    const = np.ones((400, 3))
    robot = compute_stats(const, rng.normal(0, 0.5, (400, 2)), std_floor=0.05, source="r")
    assert robot.state_std == [0.05] * 3  # constant dimensions get the floor, not 0
    norm = Normalizer({"human": human, "robot": robot})
    state = torch.tensor([[5.0, 5.0, 5.0], [1.0, 1.0, 1.0]])
    emb = torch.tensor([norm.index("human"), norm.index("robot")])
    out = norm.normalize_state(state, emb)
    assert out[1].abs().max() < 1e-6  # robot sample at the robot mean
    assert (out[0].abs() < 0.2).all()  # human sample near the human mean
    actions = torch.randn(2, 4, 2)
    back = norm.unnormalize_action(norm.normalize_action(actions, emb), emb)
    assert torch.allclose(back, actions, atol=1e-5)
    with pytest.raises(HumdexError, match="no normalisation stats for embodiment 'sim'"):
        norm.index("sim")
    with pytest.raises(HumdexError, match="NaN"):
        compute_stats(np.array([[np.nan]]), np.zeros((1, 1)))


def test_episode_sizes_must_match_the_recording_format(tmp_path):
    bad = Episode(
        states=np.zeros((3, 5), np.float32),
        actions=np.zeros((3, 75), np.float32),
        frames=np.zeros((3, 8, 8, 3), np.uint8),
    )
    with pytest.raises(HumdexError, match="71-D"):
        write_recording([bad], tmp_path / "rec")
