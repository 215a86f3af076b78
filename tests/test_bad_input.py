"""Bad input on every command, as a careless or unlucky user gives it: each case must end with
exit 2, exactly one `humdex: error:` line saying what was expected, no traceback, and the case's
folder byte-identical afterwards (no partial output, no input touched: the data-loss cases).

The cases run in-process through `humdex.cli.main` (fast); a few run as real subprocesses at the
end to prove the exit status and the absence of a traceback end to end.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bad_inputs import (
    act_checkpoint,
    build_material,
    bvh,
    deep_bvh,
    edit_json,
    empty_recording,
    millimetres,
    nan_stats,
    npz,
    torn_data_json_without_journal,
    truncated,
    walk_bvh,
    write,
    write_motion,
    zero_std,
)
from humdex.cli import main


@pytest.fixture(scope="module")
def material(tmp_path_factory):
    """The files every case starts from (a fresh copy per case)."""
    return build_material(tmp_path_factory.mktemp("material"))


# ---------------------------------------------------------------------------- the table
# (id, argv with {t} for the case folder, text the error line must contain, setup or None)

RB = ["retarget", "body"]
RH = ["retarget", "hand"]
TIPS = ["--format", "fingertips5", "--side", "right", "--method", "opt", "--quiet"]
EXPORT = ["dataset", "export", "{t}/rec", "--no-progress"]
TRAIN = ["train", "act", "--dataset", "{t}/ds", "--out", "{t}/run", "--preset", "tiny"]
DEPLOY = ["deploy", "--policy", "{t}/ckpt"]
HT = ["hand", "train", "{t}/hand.npz", "--out", "{t}/m.safetensors", "--quiet"]
HS = ["hand-server", "--driver", "loopback-test", "--redis", "redis://127.0.0.1:1/0"]

CASES = [
    # --- data loss: the exporter and repair never delete what they did not write
    (
        "export-out-is-input",
        [*EXPORT, "--out", "{t}/rec", "--overwrite"],
        "overlaps the input",
        None,
    ),
    ("export-out-is-parent", [*EXPORT, "--out", "{t}", "--overwrite"], "overlaps the input", None),
    ("export-out-inside-input", [*EXPORT, "--out", "{t}/rec/ds", "--overwrite"], "overlaps", None),
    (
        "export-overwrite-foreign",
        [*EXPORT, "--out", "{t}/mine", "--overwrite"],
        "not a previous humdex export",
        write("mine/thesis.tex", "keep me"),
    ),
    ("export-exists", [*EXPORT, "--out", "{t}/ds"], "pass --overwrite", None),
    ("export-out-is-file", [*EXPORT, "--out", "{t}/walk.bvh"], "is a file", None),
    (
        "export-missing-recording",
        ["dataset", "export", "{t}/nope", "--out", "{t}/x"],
        "not found",
        None,
    ),
    (
        "export-no-complete",
        ["dataset", "export", "{t}/empty", "--out", "{t}/x", "--no-progress"],
        "no complete episode",
        empty_recording,
    ),
    ("export-crf-0", [*EXPORT, "--out", "{t}/x", "--crf", "0"], "crf must be a positive", None),
    ("export-gop-neg", [*EXPORT, "--out", "{t}/x", "--gop", "-1"], "gop must be a positive", None),
    (
        "export-fps-text",
        [*EXPORT, "--out", "{t}/x"],
        "info.fps must be a number",
        edit_json("rec/episode_0000/data.json", lambda d: d["info"].__setitem__("fps", "fast")),
    ),
    (
        "export-fps-0",
        [*EXPORT, "--out", "{t}/x"],
        "info.fps must be a number",
        edit_json("rec/episode_0000/data.json", lambda d: d["info"].__setitem__("fps", 0)),
    ),
    (
        "export-frame-not-object",
        [*EXPORT, "--out", "{t}/x"],
        "frame 1 is not an object",
        edit_json("rec/episode_0000/data.json", lambda d: d["data"].__setitem__(1, 5)),
    ),
    (
        "export-image-outside",
        [*EXPORT, "--out", "{t}/x"],
        "leaves the episode folder",
        edit_json(
            "rec/episode_0000/data.json",
            lambda d: d["data"][0].__setitem__("rgb", "../../walk.bvh"),
        ),
    ),
    (
        "export-nan-action",
        [*EXPORT, "--out", "{t}/x"],
        "NaN or infinite",
        edit_json(
            "rec/episode_0000/data.json",
            lambda d: d["data"][1].__setitem__("action_body", [1e999] * 35),
        ),
    ),
    (
        "view-fps-text",
        ["dataset", "view", "{t}/rec", "--out", "{t}/v.png"],
        "info.fps",
        edit_json("rec/episode_0000/data.json", lambda d: d["info"].__setitem__("fps", "fast")),
    ),
    (
        "repair-torn-no-journal",
        ["dataset", "repair", "{t}/rec"],
        "cannot repair episode_0000",
        torn_data_json_without_journal,
    ),
    ("repair-missing", ["dataset", "repair", "{t}/nope"], "not found", None),
    ("repair-file", ["dataset", "repair", "{t}/walk.bvh"], "not found", None),
    # --- retarget body: BVH content
    ("bvh-missing", [*RB, "{t}/none.bvh", "--out", "{t}/o.npz"], "file not found", None),
    ("bvh-folder", [*RB, "{t}/rec", "--out", "{t}/o.npz"], "is a folder", None),
    ("bvh-empty", [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"], "empty file", write("bad.bvh", "")),
    (
        "bvh-garbage",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "expected 'HIERARCHY'",
        write("bad.bvh", "\x00\x01 garbage"),
    ),
    (
        "bvh-binary",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "bad.bvh",
        write("bad.bvh", b"\xff\xfe\x00\x81"),
    ),
    (
        "bvh-truncated",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "bad.bvh",
        lambda t: (t / "bad.bvh").write_text(walk_bvh()[:600]),
    ),
    (
        "bvh-frame-time-1e-300",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "Frame Time in seconds",
        bvh(frame_time="1e-300"),
    ),
    (
        "bvh-frame-time-0",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "Frame Time",
        bvh(frame_time="0"),
    ),
    (
        "bvh-frame-time-nan",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "Frame Time",
        bvh(frame_time="nan"),
    ),
    (
        "bvh-frame-time-neg",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "Frame Time",
        bvh(frame_time="-0.03"),
    ),
    (
        "bvh-frame-time-huge",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "Frame Time",
        bvh(frame_time="1e6"),
    ),
    (
        "bvh-frame-time-text",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "expected a number",
        bvh(frame_time="fast"),
    ),
    (
        "bvh-channel-1e308",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "within ±1e+06",
        bvh(value="1e308"),
    ),
    (
        "bvh-channel-1e7",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "within ±1e+06",
        bvh(value="1e7"),
    ),
    ("bvh-channel-nan", [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"], "finite", bvh(value="nan")),
    ("bvh-channel-inf", [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"], "finite", bvh(value="-inf")),
    (
        "bvh-channel-text",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "expected a number",
        bvh(value="x"),
    ),
    (
        "bvh-offset-huge",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "OFFSET values within",
        lambda t: (t / "bad.bvh").write_text(
            walk_bvh().replace("OFFSET 0 95 0", "OFFSET 0 1e300 0", 1)
        ),
    ),
    (
        "bvh-root-5km",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "the robot command leaves its bounds",
        lambda t: (t / "bad.bvh").write_text(walk_bvh(height="500000")),
    ),
    (
        "bvh-3000-levels",
        [*RB, "{t}/deep.bvh", "--out", "{t}/o.npz"],
        "nested JOINT levels",
        deep_bvh,
    ),
    (
        "bvh-frames-too-many",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "truncated MOTION",
        lambda t: (t / "bad.bvh").write_text(walk_bvh().replace("Frames: 5", "Frames: 9")),
    ),
    (
        "bvh-frames-negative",
        [*RB, "{t}/bad.bvh", "--out", "{t}/o.npz"],
        "frames",
        lambda t: (t / "bad.bvh").write_text(walk_bvh().replace("Frames: 5", "Frames: -1")),
    ),
    # --- retarget body: options
    ("rb-out-txt", [*RB, "{t}/walk.bvh", "--out", "{t}/o.txt"], "ending in .npz", None),
    (
        "rb-out-folder",
        [*RB, "{t}/walk.bvh", "--out", "{t}/rec.npz"],
        "is a folder",
        lambda t: (t / "rec.npz").mkdir(),
    ),
    (
        "rb-out-no-parent",
        [*RB, "{t}/walk.bvh", "--out", "{t}/no/such/o.npz"],
        "does not exist",
        None,
    ),
    ("rb-out-proc", [*RB, "{t}/walk.bvh", "--out", "/proc/humdex/o.npz"], "does not exist", None),
    (
        "rb-render-gif",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--render", "{t}/o.gif"],
        ".png or .mp4",
        None,
    ),
    (
        "rb-render-proc",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--render", "/proc/o.png"],
        "cannot write",
        None,
    ),
    (
        "rb-height-cm",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--height", "175"],
        "in metres: 1.75?",
        None,
    ),
    (
        "rb-height-nan",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--height", "nan"],
        "finite",
        None,
    ),
    (
        "rb-height-neg",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--height", "-1"],
        "metres",
        None,
    ),
    (
        "rb-rate-0",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--command-rate", "0"],
        "1 to 1000 Hz",
        None,
    ),
    (
        "rb-frames-empty",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--frames", "3:3"],
        "selects no frame",
        None,
    ),
    (
        "rb-frames-text",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--frames", "a:b"],
        "expected A:B",
        None,
    ),
    (
        "rb-config-missing",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--config", "{t}/c.yaml"],
        "not found",
        None,
    ),
    (
        "rb-config-typo",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--config", "{t}/c.yaml"],
        "segment_wieght",
        write("c.yaml", "segment_wieght: 3\n"),
    ),
    (
        "rb-profile-missing",
        [*RB, "{t}/walk.bvh", "--out", "{t}/o.npz", "--profile", "{t}/p.yaml"],
        "p.yaml",
        None,
    ),
    # --- retarget hand
    ("rh-missing", [*RH, "{t}/none.npy", *TIPS, "--out", "{t}/o.npz"], "not found", None),
    (
        "rh-text",
        [*RH, "{t}/k.npy", *TIPS, "--out", "{t}/o.npz"],
        "not a readable .npy",
        write("k.npy", "hello"),
    ),
    (
        "rh-truncated",
        [*RH, "{t}/tips.npy", *TIPS, "--out", "{t}/o.npz"],
        "not a readable .npy",
        truncated("tips.npy"),
    ),
    ("rh-npz", [*RH, "{t}/hand.npz", *TIPS, "--out", "{t}/o.npz"], "got an .npz archive", None),
    (
        "rh-pickle",
        [*RH, "{t}/k.npy", *TIPS, "--out", "{t}/o.npz"],
        "never loaded",
        lambda t: np.save(t / "k.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True),
    ),
    (
        "rh-strings",
        [*RH, "{t}/k.npy", *TIPS, "--out", "{t}/o.npz"],
        "numeric array",
        lambda t: np.save(t / "k.npy", np.array(["a", "b"])),
    ),
    (
        "rh-shape",
        [*RH, "{t}/k.npy", *TIPS, "--out", "{t}/o.npz"],
        "shape",
        lambda t: np.save(t / "k.npy", np.zeros((4, 20, 3))),
    ),
    (
        "rh-all-nan",
        [*RH, "{t}/k.npy", *TIPS, "--out", "{t}/o.npz"],
        "no frame has finite",
        lambda t: np.save(t / "k.npy", np.full((3, 5, 3), np.nan)),
    ),
    (
        "rh-millimetres",
        [*RH, "{t}/mm.npy", *TIPS, "--out", "{t}/o.npz"],
        "millimetres: divide by 1000",
        millimetres,
    ),
    (
        "rh-centimetres",
        [*RH, "{t}/cm.npy", *TIPS, "--out", "{t}/o.npz"],
        "centimetres: divide by 100",
        lambda t: np.save(t / "cm.npy", np.load(t / "tips.npy") * 100.0),
    ),
    (
        "rh-tiny",
        [*RH, "{t}/s.npy", *TIPS, "--out", "{t}/o.npz"],
        "expected keypoints in metres",
        lambda t: np.save(t / "s.npy", np.load(t / "tips.npy") * 1e-3),
    ),
    ("rh-out-txt", [*RH, "{t}/tips.npy", *TIPS, "--out", "{t}/x.txt"], "ending in .npz", None),
    (
        "rh-out-folder",
        [*RH, "{t}/tips.npy", *TIPS, "--out", "{t}/d.npz"],
        "is a folder",
        lambda t: (t / "d.npz").mkdir(),
    ),
    (
        "rh-format",
        [*RH, "{t}/tips.npy", "--format", "leap", "--side", "right", "--out", "{t}/o.npz"],
        "unknown hand keypoint format",
        None,
    ),
    (
        "rh-side",
        [*RH, "{t}/tips.npy", "--format", "fingertips5", "--side", "up", "--out", "{t}/o.npz"],
        "invalid choice",
        None,
    ),
    (
        "rh-model-missing",
        [
            *RH,
            "{t}/tips.npy",
            "--format",
            "fingertips5",
            "--side",
            "right",
            "--method",
            "mlp",
            "--model",
            "{t}/none.safetensors",
            "--out",
            "{t}/o.npz",
        ],
        "none.safetensors",
        None,
    ),
    # --- sim
    # --- dataset stats and replay
    ("stats-missing", ["dataset", "stats", "{t}/nope"], "no such folder", None),
    (
        "stats-json-folder",
        ["dataset", "stats", "{t}/rec", "--json", "{t}/rec"],
        "expected a file name ending in .json",
        None,
    ),
    (
        "stats-json-proc",
        ["dataset", "stats", "{t}/rec", "--json", "/proc/stats.json"],
        "cannot write",
        None,
    ),
    ("replay-missing", ["replay", "{t}/nope.npz"], "not found", None),
    ("replay-not-a-motion", ["replay", "{t}/walk.bvh", "--seconds", "1"], "walk.bvh", None),
    (
        "replay-seconds-0",
        ["replay", "{t}/motion.npz", "--seconds", "0"],
        "expected a number > 0",
        None,
    ),
    ("replay-seconds-nan", ["replay", "{t}/motion.npz", "--seconds", "nan"], "finite", None),
    (
        "replay-stats-folder",
        ["replay", "{t}/motion.npz", "--stats", "{t}/rec"],
        "is a folder",
        None,
    ),
    (
        "replay-stats-is-source",
        ["replay", "{t}/motion.npz", "--stats", "{t}/motion.npz"],
        "--stats",
        None,
    ),
    (
        "replay-config-missing",
        ["replay", "{t}/motion.npz", "--config", "{t}/nope.yaml"],
        "not found",
        None,
    ),
    (
        "replay-robot-mode",
        ["replay", "{t}/motion.npz", "--robot-mode", "fly"],
        "invalid choice",
        None,
    ),
    # --- simulated tasks: task list, collect, sim --task
    ("task-list-unknown", ["task", "list", "--task", "nope"], "unknown task", None),
    ("task-list-seed-text", ["task", "list", "--seed", "three"], "integer", None),
    ("task-list-seed-neg", ["task", "list", "--seed", "-1"], "expected an integer >= 0", None),
    ("task-list-render-file", ["task", "list", "--render", "{t}/walk.bvh"], "is a file", None),
    ("collect-unknown-task", ["collect", "--task", "nope"], "unknown task", None),
    (
        "collect-unknown-variant",
        ["collect", "--task", "pick_bread", "--variant", "moon"],
        "has no variant",
        None,
    ),
    (
        "collect-episodes-0",
        ["collect", "--task", "pick_bread", "--episodes", "0"],
        "expected an integer >= 1",
        None,
    ),
    ("collect-seed-text", ["collect", "--task", "pick_bread", "--seed", "1.5"], "integer", None),
    (
        "collect-out-file",
        ["collect", "--task", "pick_bread", "--out", "{t}/walk.bvh"],
        "is a file",
        None,
    ),
    (
        "collect-camera-size",
        ["collect", "--task", "pick_bread", "--out", "{t}/rec2", "--camera", "big"],
        "camera must look like",
        None,
    ),
    (
        "eval-unknown-task",
        ["eval", "--policy", "idle", "--task", "nope", "--out", "{t}/ev"],
        "unknown task",
        None,
    ),
    (
        "eval-unknown-variant",
        [
            "eval",
            "--policy",
            "idle",
            "--task",
            "pick_bread",
            "--variant",
            "moon",
            "--out",
            "{t}/ev",
        ],
        "has no variant",
        None,
    ),
    (
        "eval-seed-text",
        ["eval", "--policy", "idle", "--task", "pick_bread", "--seed", "two", "--out", "{t}/ev"],
        "integer",
        None,
    ),
    (
        "eval-trials-0",
        ["eval", "--policy", "idle", "--task", "pick_bread", "--trials", "0", "--out", "{t}/ev"],
        "expected an integer >= 1",
        None,
    ),
    (
        "eval-policy-missing",
        ["eval", "--policy", "{t}/none", "--task", "pick_bread", "--out", "{t}/ev"],
        "not a checkpoint folder",
        None,
    ),
    (
        "eval-replay-not-episode",
        ["eval", "--policy", "replay:{t}/ckpt", "--task", "pick_bread", "--out", "{t}/ev"],
        "not a recorded episode folder",
        None,
    ),
    (
        "eval-policy-other-sizes",
        ["eval", "--policy", "{t}/small", "--task", "pick_bread", "--out", "{t}/ev"],
        "12-D states to 7-D actions; the robot needs 71 -> 75",
        act_checkpoint("small", 12, 7),
    ),
    (
        "eval-garbage-weights",
        ["eval", "--policy", "{t}/ckpt", "--task", "pick_bread", "--out", "{t}/ev"],
        "not a readable safetensors file",
        None,
    ),
    ("sim-task-unknown", ["sim", "--task", "nope"], "unknown task", None),
    (
        "sim-task-seed-neg",
        ["sim", "--task", "pick_bread", "--seed", "-3"],
        "expected an integer >= 0",
        None,
    ),
    (
        "sim-task-replay",
        ["sim", "--task", "pick_bread", "--replay", "{t}/walk.bvh"],
        "do not go together",
        None,
    ),
    (
        "experiment-hand-trials-0",
        ["experiment", "hand-retargeting", "--trials", "0"],
        "expected an integer >= 1",
        None,
    ),
    (
        "experiment-hand-seed-text",
        ["experiment", "hand-retargeting", "--seed", "x"],
        "integer",
        None,
    ),
    (
        "experiment-hand-subtask",
        ["experiment", "hand-retargeting", "--subtasks", "juggling"],
        "juggling",
        None,
    ),
    (
        "experiment-hand-input",
        ["experiment", "hand-retargeting", "--inputs", "telepathy"],
        "telepathy",
        None,
    ),
    (
        "experiment-hand-out-file",
        ["experiment", "hand-retargeting", "--out", "{t}/walk.bvh"],
        "is a file",
        None,
    ),
    # --- mocap replay: a BVH file played as a suit's stream
    (
        "mocap-replay-missing",
        ["mocap", "replay", "{t}/nope.bvh", "--as", "xsens://127.0.0.1:9763"],
        "not found",
        None,
    ),
    (
        "mocap-replay-scheme",
        ["mocap", "replay", "{t}/walk.bvh", "--as", "vmc://127.0.0.1:39539"],
        "expected one of",
        None,
    ),
    (
        "mocap-replay-options",
        ["mocap", "replay", "{t}/walk.bvh", "--as", "rokoko://127.0.0.1:14043?actor=a"],
        "no ?options",
        None,
    ),
    (
        "mocap-replay-speed-0",
        ["mocap", "replay", "{t}/walk.bvh", "--as", "xsens://127.0.0.1:9763", "--speed", "0"],
        "expected a number > 0",
        None,
    ),
    (
        "mocap-replay-seconds-nan",
        ["mocap", "replay", "{t}/walk.bvh", "--as", "xsens://127.0.0.1:9763", "--seconds", "nan"],
        "finite",
        None,
    ),
    (
        "mocap-replay-tpose-neg",
        ["mocap", "replay", "{t}/walk.bvh", "--as", "xsens://127.0.0.1:9763", "--tpose", "-1"],
        ">= 0",
        None,
    ),
    (
        "mocap-replay-hands-axis",
        [
            "mocap",
            "replay",
            "{t}/walk.bvh",
            "--as",
            "axis+udp://127.0.0.1:7002",
            "--hands",
            "{t}/walk.bvh",
        ],
        "--hands is for xsens",
        None,
    ),
    (
        "mocap-replay-side",
        [
            "mocap",
            "replay",
            "{t}/walk.bvh",
            "--as",
            "xsens://127.0.0.1:9763",
            "--hand-side",
            "middle",
        ],
        "invalid choice",
        None,
    ),
    ("sim-seconds-nan", ["sim", "--seconds", "nan"], "expected a finite number", None),
    ("sim-seconds-neg", ["sim", "--seconds", "-1"], "expected a number > 0", None),
    ("sim-seconds-0", ["sim", "--seconds", "0"], "expected a number > 0", None),
    ("sim-seconds-inf", ["sim", "--seconds", "inf"], "finite", None),
    ("sim-seconds-text", ["sim", "--seconds", "ten"], "expected a number", None),
    (
        "sim-replay-missing",
        ["sim", "--replay", "{t}/none.npz", "--no-policy"],
        "file not found",
        None,
    ),
    (
        "sim-replay-garbage",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "not a readable .npz",
        write("m.npz", b"PK\x03\x04 not a zip"),
    ),
    (
        "sim-replay-text",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "not a readable .npz",
        write("m.npz", "hello"),
    ),
    (
        "sim-replay-truncated",
        ["sim", "--replay", "{t}/motion.npz", "--no-policy"],
        "not a readable .npz",
        truncated("motion.npz"),
    ),
    (
        "sim-replay-npy",
        ["sim", "--replay", "{t}/tips.npy", "--no-policy"],
        "single .npy array",
        None,
    ),
    (
        "sim-replay-missing-key",
        ["sim", "--replay", "{t}/hand.npz", "--no-policy"],
        "root_pos",
        None,
    ),
    (
        "sim-replay-fps-0",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "fps must be a positive",
        npz("m.npz", fps=np.array(0.0)),
    ),
    (
        "sim-replay-fps-nan",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "fps must be a positive",
        npz("m.npz", fps=np.array(np.nan)),
    ),
    (
        "sim-replay-one-frame",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "at least 2 frames",
        lambda t: write_motion(t / "m.npz", n=1),
    ),
    (
        "sim-replay-shapes",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "inconsistent shapes",
        npz("m.npz", dof_pos=np.zeros((60, 23))),
    ),
    (
        "sim-replay-1e20",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "outside the robot's bounds",
        npz("m.npz", root_pos=lambda a: (a.__setitem__((slice(30, None), 2), 1e20), a)[1]),
    ),
    (
        "sim-replay-joint-1e3",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "joint 3 target",
        npz("m.npz", dof_pos=lambda a: (a.__setitem__((slice(None), 3), 1e3), a)[1]),
    ),
    (
        "sim-replay-nan",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "NaN or inf",
        npz("m.npz", dof_pos=lambda a: (a.__setitem__((5, 0), np.nan), a)[1]),
    ),
    (
        "sim-replay-zero-quat",
        ["sim", "--replay", "{t}/m.npz", "--no-policy"],
        "unit length",
        npz("m.npz", root_rot_xyzw=np.zeros((60, 4))),
    ),
    (
        "sim-report-folder",
        ["sim", "--replay", "{t}/motion.npz", "--report", "{t}/rec"],
        "is a folder",
        None,
    ),
    (
        "sim-report-proc",
        ["sim", "--replay", "{t}/motion.npz", "--report", "/proc/r.json"],
        "cannot write",
        None,
    ),
    ("sim-report-no-replay", ["sim", "--report", "{t}/r.json"], "--report needs --replay", None),
    (
        "sim-camera-0x0",
        ["sim", "--camera", "0x0@30", "--redis", "redis://127.0.0.1:1/0"],
        "out of range",
        None,
    ),
    (
        "sim-camera-fps-0",
        ["sim", "--camera", "640x480@0", "--redis", "redis://127.0.0.1:1/0"],
        "out of range",
        None,
    ),
    (
        "hd-seed-neg",
        ["hand", "dataset", "--frames", "3", "--seed", "-1", "--out", "{t}/h.npz"],
        ">= 0",
        None,
    ),
    (
        "sim-report-is-replay",
        ["sim", "--replay", "{t}/motion.npz", "--report", "{t}/motion.npz"],
        "is also an input",
        None,
    ),
    (
        "deploy-report-in-checkpoint",
        [*DEPLOY, "--report", "{t}/ckpt/stats.json"],
        "is also an input",
        None,
    ),
    (
        "teleop-stats-is-calibration",
        ["teleop", "--calibration", "{t}/c.json", "--stats", "{t}/c.json", "--no-fetch"],
        "is also an input",
        write("c.json", "{}"),
    ),
    ("sim-config-missing", ["sim", "--config", "{t}/none.yaml"], "not found", None),
    ("sim-redis-url", ["sim", "--redis", "http://localhost"], "redis://", None),
    # --- record
    ("record-fps-0", ["record", "--fps", "0"], "0.1 to 1000 frames per second", None),
    ("record-fps-neg", ["record", "--fps", "-30"], "frames per second", None),
    ("record-fps-nan", ["record", "--fps", "nan"], "finite", None),
    ("record-duration-neg", ["record", "--duration", "-1"], "expected a number > 0", None),
    ("record-episodes-0", ["record", "--episodes", "0"], "integer >= 1", None),
    ("record-episode-seconds-0", ["record", "--episode-seconds", "0"], "> 0", None),
    ("record-out-file", ["record", "--out", "{t}/walk.bvh"], "is a file", None),
    (
        "record-redis-url",
        ["record", "--redis", "tcp://x", "--out", "{t}/r", "--keys", "none"],
        "redis://",
        None,
    ),
    (
        "record-config-fps",
        ["record", "--config", "{t}/r.yaml", "--out", "{t}/r"],
        "fps",
        write("r.yaml", "fps: 0\n"),
    ),
    # --- dataset view
    (
        "view-missing",
        ["dataset", "view", "{t}/nope", "--out", "{t}/v.png"],
        "folder not found",
        None,
    ),
    (
        "view-frames-0",
        ["dataset", "view", "{t}/ds", "--frames", "0", "--out", "{t}/v.png"],
        "integer >= 1",
        None,
    ),
    (
        "view-frames-neg",
        ["dataset", "view", "{t}/ds", "--frames", "-3", "--out", "{t}/v.png"],
        ">= 1",
        None,
    ),
    (
        "view-episode-neg",
        ["dataset", "view", "{t}/ds", "--episode", "-1", "--out", "{t}/v.png"],
        ">= 0",
        None,
    ),
    (
        "view-episode-99",
        ["dataset", "view", "{t}/ds", "--episode", "99", "--out", "{t}/v.png"],
        "out of range",
        None,
    ),
    ("view-out-gif", ["dataset", "view", "{t}/ds", "--out", "{t}/v.gif"], ".png or .mp4", None),
    (
        "view-out-folder",
        ["dataset", "view", "{t}/ds", "--out", "{t}/d.png"],
        "is a folder",
        lambda t: (t / "d.png").mkdir(),
    ),
    (
        "view-max-seconds-0",
        ["dataset", "view", "{t}/ds", "--max-seconds", "0", "--out", "{t}/v.mp4"],
        "> 0",
        None,
    ),
    # --- train act
    (
        "train-lr-nan",
        [*TRAIN, "--steps", "2", "--lr", "nan"],
        "argument --lr: expected a finite",
        None,
    ),
    (
        "train-lr-neg",
        [*TRAIN, "--steps", "2", "--lr", "-1"],
        "argument --lr: expected a number >= 0",
        None,
    ),
    (
        "train-batch-0",
        [*TRAIN, "--steps", "2", "--batch-size", "0"],
        "argument --batch-size: expected an integer >= 1",
        None,
    ),
    ("train-steps-0", [*TRAIN, "--steps", "0"], "argument --steps: expected an integer >= 1", None),
    ("train-steps-neg", [*TRAIN, "--steps", "-5"], "argument --steps", None),
    ("train-epochs-0", [*TRAIN, "--epochs", "0"], "argument --epochs: expected a number > 0", None),
    ("train-no-length", TRAIN, "give --steps or --epochs", None),
    (
        "train-val-1.5",
        [*TRAIN, "--steps", "2", "--val-fraction", "1.5"],
        "val_fraction: Input should",
        None,
    ),
    (
        "train-val-neg",
        [*TRAIN, "--steps", "2", "--val-fraction", "-0.1"],
        "val_fraction: Input should",
        None,
    ),
    (
        "train-warmup-neg",
        [*TRAIN, "--steps", "2", "--warmup-steps", "-1"],
        "argument --warmup-steps",
        None,
    ),
    (
        "train-grad-clip-0",
        [*TRAIN, "--steps", "2", "--grad-clip", "0"],
        "argument --grad-clip",
        None,
    ),
    ("train-device-cuda7", [*TRAIN, "--steps", "2", "--device", "cuda:7"], "cuda:7", None),
    ("train-device-tpu", [*TRAIN, "--steps", "2", "--device", "tpu"], "device 'tpu'", None),
    ("train-out-file", [*TRAIN[:5], "{t}/walk.bvh", "--steps", "2"], "is a file", None),
    ("train-out-proc", [*TRAIN[:5], "/proc/run", "--steps", "2"], "not writable", None),
    (
        "train-dataset-missing",
        ["train", "act", "--dataset", "{t}/nope", "--out", "{t}/run", "--steps", "2"],
        "not found",
        None,
    ),
    ("train-preset", [*TRAIN[:6], "--preset", "huge", "--steps", "2"], "invalid choice", None),
    ("train-set", [*TRAIN, "--steps", "2", "--set", "oops"], "FIELD=VALUE", None),
    # --- deploy
    ("deploy-missing", ["deploy", "--policy", "{t}/nope"], "not an ACT checkpoint", None),
    ("deploy-garbage-weights", DEPLOY, "not a readable safetensors file", None),
    (
        "deploy-truncated-weights",
        DEPLOY,
        "not a readable safetensors file",
        lambda t: (t / "ckpt" / "model.safetensors").write_bytes(
            b'\x80\x00\x00\x00\x00\x00\x00\x00{"a'
        ),
    ),
    (
        "deploy-empty-weights",
        DEPLOY,
        "not a readable safetensors file",
        write("ckpt/model.safetensors", b""),
    ),
    (
        "deploy-nan-stats",
        DEPLOY,
        "action_std must be a list of finite numbers",
        edit_json("ckpt/stats.json", nan_stats),
    ),
    (
        "deploy-zero-std",
        DEPLOY,
        "state_std must be positive",
        edit_json("ckpt/stats.json", zero_std),
    ),
    (
        "deploy-config-garbage",
        DEPLOY,
        "unreadable checkpoint metadata",
        write("ckpt/config.json", "{"),
    ),
    ("deploy-seconds-0", [*DEPLOY, "--seconds", "0"], "> 0", None),
    ("deploy-seconds-nan", [*DEPLOY, "--seconds", "nan"], "finite", None),
    ("deploy-report-folder", [*DEPLOY, "--report", "{t}/rec"], "is a folder", None),
    ("deploy-device", [*DEPLOY, "--device", "cuda:7"], "cuda:7", None),
    (
        "deploy-threads-0",
        [*DEPLOY, "--threads", "0"],
        "argument --threads: expected an integer >= 1",
        None,
    ),
    (
        "deploy-ensemble-neg",
        [*DEPLOY, "--ensemble-k", "-1"],
        "argument --ensemble-k: expected a number >= 0",
        None,
    ),
    ("deploy-replan-0", [*DEPLOY, "--replan-every", "0"], "argument --replan-every", None),
    # --- hand dataset / train / eval / server
    ("hd-frames-0", ["hand", "dataset", "--frames", "0", "--out", "{t}/h.npz"], ">= 1", None),
    (
        "hd-out-txt",
        ["hand", "dataset", "--frames", "5", "--out", "{t}/h.txt"],
        "ending in .npz",
        None,
    ),
    (
        "hd-out-no-parent",
        ["hand", "dataset", "--frames", "5", "--out", "{t}/no/h.npz"],
        "does not exist",
        None,
    ),
    (
        "ht-missing",
        ["hand", "train", "{t}/none.npz", "--out", "{t}/m.safetensors"],
        "file not found",
        None,
    ),
    ("ht-truncated", HT, "not a readable .npz", truncated("hand.npz")),
    ("ht-garbage", HT, "not a readable .npz", write("hand.npz", b"PK\x03\x04garbage")),
    (
        "ht-not-hand",
        ["hand", "train", "{t}/motion.npz", "--out", "{t}/m.safetensors"],
        "not a hand dataset",
        None,
    ),
    ("ht-epochs-0", [*HT, "--epochs", "0"], ">= 1", None),
    ("ht-lr-nan", [*HT, "--lr", "nan"], "finite", None),
    ("ht-val-1.5", [*HT, "--val-fraction", "1.5"], "between 0 and 1", None),
    ("ht-batch-1", [*HT, "--batch-size", "1"], "--batch-size >= 2", None),
    (
        "ht-out-txt",
        ["hand", "train", "{t}/hand.npz", "--out", "{t}/m.txt"],
        "ending in .safetensors",
        None,
    ),
    ("he-report-file", ["hand", "eval", "--report", "{t}/walk.bvh"], "is a file", None),
    ("he-heldout-0", ["hand", "eval", "--report", "{t}/r", "--heldout-frames", "0"], ">= 1", None),
    ("hs-seconds-neg", [*HS, "--seconds", "-1"], "> 0", None),
    ("hs-rate-0", [*HS, "--rate", "0"], "rate", None),
    ("hs-cutoff-nan", [*HS, "--cutoff", "nan"], "cutoff", None),
    ("hs-side", [*HS, "--side", "up"], "invalid choice", None),
    ("hs-unreachable", [*HS, "--seconds", "0.1"], "cannot reach Redis", None),
    # --- demo / teleop
    ("demo-seconds-nan", ["demo", "--fast", "--seconds", "nan", "--no-fetch"], "finite", None),
    ("demo-rate-0", ["demo", "--rate", "0", "--no-fetch"], "1 to 1000 Hz", None),
    (
        "demo-port-0",
        ["demo", "--viz", "--viz-port", "0", "--no-fetch"],
        "port from 1 to 65535",
        None,
    ),
    (
        "demo-stats-folder",
        ["demo", "--seconds", "1", "--stats", "{t}/rec", "--no-fetch"],
        "is a folder",
        None,
    ),
    (
        "demo-stats-proc",
        ["demo", "--seconds", "1", "--stats", "/proc/s.json", "--no-fetch"],
        "cannot write",
        None,
    ),
    ("teleop-height-cm", ["teleop", "--height", "175", "--no-fetch"], "in metres: 1.75?", None),
    ("teleop-port", ["teleop", "--viz-port", "70000", "--no-fetch"], "port", None),
    ("teleop-stats-folder", ["teleop", "--stats", "{t}/rec", "--no-fetch"], "is a folder", None),
    (
        "teleop-keypoints-mm",
        [
            "teleop",
            "--hands",
            "keypoints:{t}/mm.npy?format=fingertips5",
            "--seconds",
            "1",
            "--no-fetch",
        ],
        "millimetres: divide by 1000",
        millimetres,
    ),
    (
        "teleop-bvh-frame-time",
        ["teleop", "--body", "bvh:{t}/bad.bvh", "--seconds", "1", "--no-fetch"],
        "Frame Time",
        bvh(frame_time="1e-300"),
    ),
    # --- the command line itself
    ("unknown-command", ["fly"], "invalid choice", None),
    ("unknown-option", ["sim", "--wings"], "unrecognized arguments", None),
    ("asset-name", ["assets", "fetch", "gpt"], "invalid choice", None),
    ("missing-required", ["retarget", "body", "{t}/walk.bvh"], "--out", None),
]


def _tree(root: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


def _argv(argv, t: Path) -> list[str]:
    return [a.replace("{t}", str(t)) for a in argv]


def test_the_table_covers_every_command_with_at_least_100_cases():
    from test_cli import _modules

    assert len(CASES) >= 100 and len({c[0] for c in CASES}) == len(CASES)
    covered = {
        tuple(a for a in argv[:2] if not a.startswith(("-", "{"))) for _, argv, _, _ in CASES
    }
    for module in _modules():
        path = tuple(module.COMMAND)
        if path[0] == "assets":
            continue  # network commands: their errors are tested in test_assets_twist2
        assert any(c[: len(path)] == path for c in covered), f"no bad-input case for {path}"


@pytest.mark.parametrize("argv, message, setup", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(
    material, tmp_path, capsys, monkeypatch, argv, message, setup
):
    t = tmp_path / "case"
    shutil.copytree(material, t)
    if setup is not None:
        setup(t)
    monkeypatch.chdir(t)
    before = _tree(t)
    capsys.readouterr()
    code = main(_argv(argv, t))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("humdex: error:")]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert message in lines[0], lines[0]
    assert "allow_pickle" not in err  # never advise unpickling a file
    assert _tree(t) == before  # nothing written, nothing deleted, every input byte-identical


@pytest.mark.parametrize(
    "case",
    [
        "export-out-is-input",
        "bvh-frame-time-1e-300",
        "sim-seconds-nan",
        "deploy-garbage-weights",
        "train-lr-nan",
        "rh-millimetres",
    ],
)
def test_end_to_end_exit_status_and_no_traceback(material, tmp_path, case):
    _, argv, message, setup = next(c for c in CASES if c[0] == case)
    t = tmp_path / "case"
    shutil.copytree(material, t)
    if setup is not None:
        setup(t)
    before = _tree(t)
    out = subprocess.run(
        [sys.executable, "-m", "humdex", *_argv(argv, t)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=t,
    )
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and out.stderr.count("humdex: error:") == 1
    assert message in out.stderr
    assert _tree(t) == before


def test_record_without_any_camera_frame_is_an_error_not_zero_episodes(
    redis_server, tmp_path, capsys
):
    from conftest import free_port

    code = main(
        [
            "record",
            "--redis",
            redis_server.url,
            "--camera",
            f"tcp://127.0.0.1:{free_port()}",
            "--out",
            str(tmp_path / "rec"),
            "--episode-seconds",
            "0.5",
            "--duration",
            "1.5",
            "--quiet",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert err[-1].startswith(
        "humdex: error: no episode recorded: still waiting for the robot head camera"
    )


def test_every_option_has_help_and_the_help_names_only_real_commands():
    import argparse

    from humdex.cli import build_parser

    parser = build_parser()
    missing = []

    def walk(p, path):
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, [*path, name])
            elif action.help is None:
                missing.append(f"{' '.join(path)} {'/'.join(action.option_strings) or action.dest}")

    walk(parser, [])
    assert missing == []
    assert "verify" not in parser.format_help()  # there is no `assets verify`


def test_an_unreachable_redis_names_the_option_that_chooses_it():
    from conftest import free_port
    from humdex.bus.redis_bus import BusConnectionError, RedisBus

    bus = RedisBus.from_url(f"redis://127.0.0.1:{free_port()}/0")
    with pytest.raises(BusConnectionError, match="pass --robot URL"):  # deploy has no --redis
        bus.ping(option="--robot")


def test_retarget_body_never_writes_non_finite_or_out_of_bounds_output():
    from humdex.commands.retarget_body import _check_output
    from humdex.errors import ParseError
    from humdex.robots import twist2 as tw

    qpos = np.zeros((3, 36))
    command = np.tile(tw.IDLE_COMMAND, (3, 1))
    _check_output("walk.bvh", qpos, command)  # a sane clip passes
    qpos[1, 7] = np.nan
    with pytest.raises(ParseError, match="1 non-finite values"):
        _check_output("walk.bvh", qpos, command)
    command[2, 2] = 4.4e306  # the command root height a 1e308 channel gave
    with pytest.raises(ParseError, match="frame 2: the robot command leaves its bounds"):
        _check_output("walk.bvh", np.zeros((3, 36)), command)
