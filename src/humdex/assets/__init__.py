"""One entry point for everything humdex loads from outside the code: robot models and policies.

- `g1`: the 29-DoF Unitree G1 from the PyPI data wheel holding MuJoCo Menagerie's `unitree_g1`.
- `cache`: the asset cache folder (`HUMDEX_ASSET_DIR`, default under the user's cache dir).

Names are resolved lazily so that `import humdex.assets` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "G1_JOINT_NAMES": "g1",
    "G1_BODY_JOINT_COUNT": "g1",
    "g1_xml_path": "g1",
    "load_g1": "g1",
    "g1_joint_limits": "g1",
    "asset_dir": "cache",
    "WUJI_JOINT_NAMES": "wuji",
    "WUJI_TIP_SITES": "wuji",
    "WUJI_PALM_BODY": "wuji",
    "wuji_hand_spec": "wuji",
    "wuji_hand_model": "wuji",
    "wuji_joint_limits": "wuji",
    "twist2_policy_path": "twist2",
    "twist2_policy_available": "twist2",
    "fetch_twist2": "twist2",
    "TWIST2_POLICY_SHA256": "twist2",
}


__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
