"""TWIST2 policy resolution: verified from the cache, one clear line when missing or corrupt."""

import pytest

from conftest import shared_path
from humdex.assets import twist2
from humdex.errors import AssetError


def test_resolves_and_verifies_from_the_cache():
    shared_path("assets", "twist2", "twist2_1017_20k.onnx")
    path = twist2.twist2_policy_path()
    assert path.name == "twist2_1017_20k.onnx"
    assert twist2.twist2_policy_available()


def test_missing_policy_says_how_to_get_it(tmp_path, monkeypatch):
    monkeypatch.setenv("HUMDEX_ASSET_DIR", str(tmp_path))
    with pytest.raises(AssetError, match="humdex assets fetch twist2"):
        twist2.twist2_policy_path()
    assert not twist2.twist2_policy_available()


def test_corrupt_policy_fails_its_checksum(tmp_path, monkeypatch):
    monkeypatch.setenv("HUMDEX_ASSET_DIR", str(tmp_path))
    (tmp_path / "twist2").mkdir()
    (tmp_path / "twist2" / "twist2_1017_20k.onnx").write_bytes(b"not a policy")
    with pytest.raises(AssetError, match="checksum"):
        twist2.twist2_policy_path()


def test_fetch_verifies_and_keeps_a_good_copy(tmp_path, monkeypatch):
    source = shared_path("assets", "twist2", "twist2_1017_20k.onnx")
    monkeypatch.setenv("HUMDEX_ASSET_DIR", str(tmp_path))
    path = twist2.fetch_twist2(url=source.as_uri(), progress=False)
    assert path == twist2.twist2_policy_path()


def test_fetch_rejects_a_wrong_file(tmp_path, monkeypatch):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"x" * 100)
    monkeypatch.setenv("HUMDEX_ASSET_DIR", str(tmp_path / "cache"))
    with pytest.raises(AssetError, match="checksum"):
        twist2.fetch_twist2(url=bad.as_uri(), progress=False)
    assert not (tmp_path / "cache" / "twist2" / "twist2_1017_20k.onnx").exists()
    assert not list((tmp_path / "cache" / "twist2").iterdir())  # no partial file left behind
