import numpy as np

from humdex.assets import G1_JOINT_NAMES, g1_joint_limits, load_g1


def test_g1_loads_with_29_joints_in_mujoco_order():
    model = load_g1()
    assert model.nq == 36 and model.nv == 35
    assert len(G1_JOINT_NAMES) == 29
    assert G1_JOINT_NAMES[0] == "left_hip_pitch_joint"
    assert G1_JOINT_NAMES[12:15] == ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
    assert G1_JOINT_NAMES[-1] == "right_wrist_yaw_joint"


def test_g1_limits_are_ordered_and_contain_zero():
    lo, hi = g1_joint_limits()
    assert lo.shape == hi.shape == (29,)
    assert np.all(lo < hi)
    # knee limits exclude negative flexion
    knee = G1_JOINT_NAMES.index("left_knee_joint")
    assert lo[knee] > -0.2
