"""The project's Wuji hand (MuJoCo model and NumPy kinematics) against the reference URDF."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared_path
from humdex.assets import (
    WUJI_JOINT_NAMES,
    WUJI_TIP_SITES,
    wuji_hand_model,
    wuji_hand_spec,
    wuji_joint_limits,
)
from humdex.errors import AssetError, HumdexError
from humdex.retarget.hand.kinematics import MujocoHandKinematics, WujiHandKinematics


class UrdfChain:
    """Independent forward kinematics of a URDF tree (revolute + fixed joints) to named links."""

    def __init__(self, path):
        root = ET.parse(path).getroot()
        self.joints = {}
        for joint in root.findall("joint"):
            origin = joint.find("origin")
            axis = joint.find("axis")
            self.joints[joint.find("child").get("link")] = dict(
                name=joint.get("name"),
                parent=joint.find("parent").get("link"),
                type=joint.get("type"),
                xyz=np.array([float(v) for v in origin.get("xyz").split()]),
                rot=Rotation.from_euler("xyz", [float(v) for v in origin.get("rpy").split()]),
                axis=None
                if axis is None
                else np.array([float(v) for v in axis.get("xyz").split()]),
                limit=None
                if joint.find("limit") is None
                else (
                    float(joint.find("limit").get("lower")),
                    float(joint.find("limit").get("upper")),
                ),
            )

    def link_position(self, link: str, q: dict[str, np.ndarray]) -> np.ndarray:
        """Position of `link` in the root frame for joint values q[name] of shape (N,)."""
        chain = []
        while link in self.joints:
            chain.append(self.joints[link])
            link = self.joints[link]["parent"]
        n = len(next(iter(q.values())))
        rot = Rotation.identity(n)
        pos = np.zeros((n, 3))
        for joint in reversed(chain):
            pos = pos + rot.apply(joint["xyz"])
            rot = rot * joint["rot"]
            if joint["type"] == "revolute":
                rot = rot * Rotation.from_rotvec(q[joint["name"]][:, None] * joint["axis"])
        return pos


@pytest.mark.parametrize("side", ["left", "right"])
def test_fingertips_match_reference_urdf(side):
    urdf = UrdfChain(shared_path("reference", "wuji_hand", "urdf", f"{side}.urdf"))
    lower, upper = wuji_joint_limits(side)
    limits = [
        urdf.joints[f"{side}_finger{i}_link{j}"]["limit"] for i in range(1, 6) for j in range(1, 5)
    ]
    np.testing.assert_allclose(np.array(limits), np.stack([lower, upper], 1))

    rng = np.random.default_rng(3 if side == "left" else 4)
    q = rng.uniform(lower, upper, size=(1000, 20))
    named = {name: q[:, i] for i, name in enumerate(WUJI_JOINT_NAMES[side])}
    expected = np.stack(
        [urdf.link_position(f"{side}_finger{i}_tip_link", named) for i in range(1, 6)], axis=1
    )  # (1000, 5, 3)

    numpy_tips = WujiHandKinematics(side).fingertips(q)
    assert np.abs(numpy_tips - expected).max() < 1e-4

    model = wuji_hand_model(side)
    data = mujoco.MjData(model)
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in WUJI_JOINT_NAMES[side]]
    sites = [model.site(n).id for n in WUJI_TIP_SITES[side]]
    mujoco_tips = np.empty_like(expected)
    for t in range(len(q)):
        data.qpos[qadr] = q[t]
        mujoco.mj_kinematics(model, data)
        mujoco_tips[t] = data.site_xpos[sites]
    assert np.abs(mujoco_tips - expected).max() < 1e-4
    # The fingers actually move over the sample: a wrong (static) model could not pass.
    assert expected.std(axis=0).min() > 5e-3


def test_jacobian_matches_finite_differences():
    kin = WujiHandKinematics("right")
    q = np.random.default_rng(0).uniform(*kin.joint_limits, size=(4, 20))
    tips, jac = kin.fingertips_and_jacobian(q)
    np.testing.assert_allclose(tips, kin.fingertips(q))
    eps = 1e-6
    for j in range(20):
        dq = np.zeros(20)
        dq[j] = eps
        numeric = (kin.fingertips(q + dq) - kin.fingertips(q - dq)) / (2 * eps)
        finger = j // 4
        np.testing.assert_allclose(jac[:, finger, :, j % 4], numeric[:, finger], atol=1e-8)
        others = [f for f in range(5) if f != finger]
        assert np.abs(numeric[:, others]).max() < 1e-9


@pytest.mark.parametrize("side", ["left", "right"])
def test_mujoco_kinematics_equals_numpy_kinematics(side):
    numpy_kin, mujoco_kin = WujiHandKinematics(side), MujocoHandKinematics(side)
    q = np.random.default_rng(1).uniform(*numpy_kin.joint_limits, size=(3, 20))
    for a, b in zip(
        numpy_kin.fingertips_and_jacobian(q), mujoco_kin.fingertips_and_jacobian(q), strict=True
    ):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(mujoco_kin.fingertips(q[0]), numpy_kin.fingertips(q[0]), atol=1e-12)


@pytest.mark.parametrize("side", ["left", "right"])
def test_model_is_simulatable_with_frames_as_documented(side):
    model = wuji_hand_model(side)
    assert model.nq == 20 and model.nu == 20 and model.nsite == 5
    assert tuple(model.joint(i).name for i in range(model.njnt)) == WUJI_JOINT_NAMES[side]
    assert all(model.body_mass[1:] > 0)
    data = mujoco.MjData(model)
    lower, upper = wuji_joint_limits(side)
    target = lower + 0.5 * (upper - lower)
    data.qpos[:] = np.clip(0.0, lower, upper)
    data.ctrl[:] = target
    model.opt.gravity[:] = 0
    for _ in range(1500):
        mujoco.mj_step(model, data)
    assert np.isfinite(data.qpos).all()
    assert np.abs(data.qpos - target).max() < 0.1  # position servos reach their targets
    # Palm frame: +z to the fingertips, +y to the thumb on the right (mirrored on the left),
    # +x out of the palm, where flexion takes the fingertips.
    tips = data.site_xpos[[model.site(n).id for n in WUJI_TIP_SITES[side]]]
    y_thumb = 1 if side == "right" else -1
    assert (tips[1:, 2] > 0.09).all() and (tips[:, 0] > 0.03).all()
    assert y_thumb * tips[1, 1] > y_thumb * tips[4, 1]


def test_official_mjcf_override(tmp_path, monkeypatch):
    path = tmp_path / "right.xml"
    path.write_text(wuji_hand_spec("right", actuators=False).to_xml())
    monkeypatch.setenv("HUMDEX_WUJI_MJCF_RIGHT", str(path))
    model = wuji_hand_model("right")
    assert model.nu == 0  # the file's model, not the built-in one
    bad = tmp_path / "bad.xml"
    bad.write_text(path.read_text().replace("right_finger3_joint2", "other_joint"))
    with pytest.raises(AssetError, match="right_finger3_joint2"):
        wuji_hand_model("right", mjcf=bad)
    with pytest.raises(AssetError, match="not found"):
        wuji_hand_model("right", mjcf=tmp_path / "missing.xml")


def test_bad_side_and_shape():
    with pytest.raises(HumdexError, match="side"):
        wuji_joint_limits("middle")
    with pytest.raises(HumdexError, match="20"):
        WujiHandKinematics("left").fingertips(np.zeros(19))
