"""The TWIST2 low-level whole-body tracking policy (`twist2_1017_20k.onnx`, MIT, amazon-far/TWIST2).

It is resolved from the asset cache (`asset_dir()/twist2/`), never from the network implicitly:
`humdex assets fetch twist2` downloads it once from a pinned commit and verifies its sha256, so a
changed or truncated file can never be loaded as the robot's controller.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import urllib.request
from pathlib import Path

from humdex.assets.cache import asset_dir
from humdex.errors import AssetError

TWIST2_POLICY_FILE = "twist2_1017_20k.onnx"
TWIST2_COMMIT = "d5c7108e9ef82d1b8770e5b692f27a1294f3aa8a"
TWIST2_POLICY_URL = f"https://raw.githubusercontent.com/amazon-far/TWIST2/{TWIST2_COMMIT}/assets/ckpts/{TWIST2_POLICY_FILE}"
TWIST2_POLICY_SHA256 = "2d1fb3a31e4e967f70ecfefc3ad1e7b2ac491677068b89f60b565a94e7735061"

_FETCH_HINT = (
    "run `humdex assets fetch twist2` (or set HUMDEX_ASSET_DIR to a folder holding twist2/)"
)


def twist2_dir() -> Path:
    return asset_dir() / "twist2"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def twist2_policy_path(verify: bool = True) -> Path:
    """Path of the verified TWIST2 policy in the cache; AssetError (one line, with the fix) if absent."""
    path = twist2_dir() / TWIST2_POLICY_FILE
    if not path.is_file():
        raise AssetError(f"TWIST2 policy not found at {path}: {_FETCH_HINT}")
    if verify:
        actual = _sha256(path)
        if actual != TWIST2_POLICY_SHA256:
            raise AssetError(
                f"TWIST2 policy at {path} fails its checksum (sha256 {actual[:12]}…, expected "
                f"{TWIST2_POLICY_SHA256[:12]}…): delete it and {_FETCH_HINT}"
            )
    return path


def twist2_policy_available() -> bool:
    """True when a verified policy is in the cache (the simulator then runs in policy mode)."""
    try:
        twist2_policy_path()
    except AssetError:
        return False
    return True


def fetch_twist2(url: str = TWIST2_POLICY_URL, force: bool = False, progress: bool = True) -> Path:
    """Download the policy into the cache and verify it; a cached verified copy is kept unless `force`.

    The file is written to a temporary name and only renamed into place after the checksum
    matches, so an interrupted download never leaves a file that looks valid.
    """
    target = twist2_dir() / TWIST2_POLICY_FILE
    if not force and target.is_file() and _sha256(target) == TWIST2_POLICY_SHA256:
        return target
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AssetError(f"cannot create the asset folder {target.parent}: {exc}") from exc
    digest = hashlib.sha256()
    fd, tmp_name = tempfile.mkstemp(prefix=".twist2-", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as out:
            try:
                response = urllib.request.urlopen(url, timeout=30)
            except (OSError, ValueError) as exc:
                raise AssetError(f"cannot download the TWIST2 policy from {url}: {exc}") from exc
            with response:
                total = int(response.headers.get("Content-Length") or 0) or None
                from tqdm import tqdm

                with tqdm(
                    total=total,
                    unit="B",
                    unit_scale=True,
                    desc=TWIST2_POLICY_FILE,
                    disable=not progress,
                ) as bar:
                    for block in iter(lambda: response.read(1 << 16), b""):
                        out.write(block)
                        digest.update(block)
                        bar.update(len(block))
        if digest.hexdigest() != TWIST2_POLICY_SHA256:
            raise AssetError(
                f"downloaded TWIST2 policy from {url} fails its checksum "
                f"(sha256 {digest.hexdigest()[:12]}…, expected {TWIST2_POLICY_SHA256[:12]}…)"
            )
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target
