"""Learned vs optimization hand retargeting on the same inputs: metrics, the canonical-pose study,
and the report folder (`humdex hand eval`).

Why a module of its own: the benchmark, the command and the tests must compute the numbers the
same way. Conventions used throughout:

- fingertip error: robot fingertip vs the human fingertip scaled per finger by the optimizer's
  human->robot factors (`HandOptimizer.scale`), wrist frame, mm;
- pinch: a thumb-finger pair is "pinched" when the human gap is under `PINCH_HUMAN` (1.5 cm);
  success when the robot's gap is then under `PINCH_ROBOT` (1 cm); the pinch-distance error is
  |robot gap - human gap| over pairs with a human gap under `PINCH_CONSIDERED` (3 cm);
- jerk: third difference of the joint trajectory times fps^3 (rad/s^3) on continuous sequences;
- sequences are run as at run time: the optimizer with its smoothness term to the previous frame
  (reset at each sequence start), the MLP frame by frame; a non-finite frame is held at the last
  good output (or the retargeter's neutral pose before the first good one), never passed on.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from humdex.errors import HumdexError
from humdex.retarget.hand.base import HandRetargeter

PINCH_HUMAN = 0.015
PINCH_ROBOT = 0.010
PINCH_CONSIDERED = 0.030
CONTACT_REACHED = {3: 0.010, 2: 0.015}  # robot thumb-to-target gap counted as contact (tip, DIP)
TIP_REACHED = 0.015  # a moved finger's tip within this of its target counts as reached
LIMIT_TOLERANCE = 1e-6  # rad: float32 rounding of an output at its limit is not a violation
UNINVOLVED_MOVED = 0.10  # rad: an uninvolved finger moving more than this vs the open hand
#: opt: the optimizer; mlp: the learned network alone; mlp_pinch: the network plus the pinch
#: closure from its output while the human pinches (humdex.retarget.hand.mlp.PinchRefinedMLP).
METHODS = ("opt", "mlp", "mlp_pinch")
REAL_RECORDING = ("data", "hands", "mediapipe21_right_dexretargeting.npy")
DEFAULT_MODEL_DIR = Path(__file__).resolve().parent


def default_model_path(side: str) -> Path:
    """The small trained model shipped with the package for `side`."""
    return DEFAULT_MODEL_DIR / f"wuji_{side}_mlp.safetensors"


def make_retargeter(method: str, side: str, model: str | Path | None = None) -> HandRetargeter:
    """The retargeter of `method` (see METHODS) for one hand; MLP from `model` or the default."""
    if method == "opt":
        from humdex.retarget.hand.optimizer import HandOptimizer

        return HandOptimizer(side)
    if method not in METHODS:
        raise HumdexError(
            f"unknown hand retargeting method {method!r}; expected one of {', '.join(METHODS)}"
        )
    from humdex.retarget.hand.mlp import MLPRetargeter, PinchRefinedMLP

    path = Path(model) if model is not None else default_model_path(side)
    if model is None and not path.is_file():
        raise HumdexError(
            f"no default {side} hand model shipped; train one: `humdex hand dataset --side {side} "
            f"--out pairs.npz && humdex hand train pairs.npz --out {path.name}` and pass --model"
        )
    net = MLPRetargeter.from_file(path)
    if net.side != side:
        raise HumdexError(f"{path} is a {net.side} hand model, but --side is {side}")
    return PinchRefinedMLP(net) if method == "mlp_pinch" else net


@dataclass
class SequenceResult:
    """What a retargeter did on one input sequence (T frames)."""

    qpos: np.ndarray  # (T, 20)
    fingertips_robot: np.ndarray  # (T, 5, 3)
    fingertips_target: np.ndarray  # (T, 5, 3) scaled human tips: what the robot should reach
    valid: np.ndarray  # (T,) the input frame was finite
    latency_us: np.ndarray  # (T,) per valid frame, NaN for held frames
    raw_violations: int  # joints outside the limits before the final clip (should be 0)


def _neutral(retargeter: HandRetargeter) -> np.ndarray:
    lower, upper = retargeter.joint_limits
    return np.clip(np.zeros(20), lower, upper)


def retarget_sequence(
    retargeter: HandRetargeter,
    fingertips: np.ndarray,
    sequence: np.ndarray | None = None,
    progress: bool = False,
) -> SequenceResult:
    """Run `retargeter` over fingertips (T, 5, 3) frame by frame as at run time (see module doc).

    `sequence` (T,) ids: the retargeter is reset where a new sequence starts.
    """
    from tqdm import tqdm

    from humdex.retarget.hand.kinematics import WujiHandKinematics
    from humdex.retarget.hand.optimizer import finger_scales

    tips = np.asarray(fingertips, dtype=float)
    if tips.ndim != 3 or tips.shape[1:] != (5, 3):
        raise HumdexError(f"fingertips must have shape (T, 5, 3), got {tips.shape}")
    lower, upper = retargeter.joint_limits
    valid = np.isfinite(tips).all(axis=(1, 2))
    qpos = np.empty((len(tips), 20))
    latency = np.full(len(tips), np.nan)
    last = _neutral(retargeter)
    violations = 0
    retargeter.reset()
    for t in tqdm(
        range(len(tips)),
        desc=f"retarget ({type(retargeter).__name__})",
        unit="frame",
        disable=not progress,
    ):
        if sequence is not None and t > 0 and sequence[t] != sequence[t - 1]:
            retargeter.reset()
            last = _neutral(retargeter)
        if valid[t]:
            start = time.perf_counter()
            raw = retargeter.retarget(tips[t])
            latency[t] = (time.perf_counter() - start) * 1e6
            violations += int(
                ((raw < lower - LIMIT_TOLERANCE) | (raw > upper + LIMIT_TOLERANCE)).sum()
            )
            if np.isfinite(raw).all():
                last = np.clip(raw, lower, upper)
        qpos[t] = last
    kin = WujiHandKinematics(retargeter.side)
    scale = finger_scales(retargeter.side)
    target = np.where(valid[:, None, None], tips, np.nan) * scale[:, None]
    return SequenceResult(qpos, kin.fingertips(qpos), target, valid, latency, violations)


def fingertip_errors_mm(result: SequenceResult) -> np.ndarray:
    """Per valid frame and finger: robot tip to scaled human tip, mm (N, 5)."""
    v = result.valid
    return np.linalg.norm(result.fingertips_robot[v] - result.fingertips_target[v], axis=-1) * 1000


def pinch_stats(human: np.ndarray, robot: np.ndarray) -> dict[str, float | int | None]:
    """Pinch success and distance error for the four thumb pairs (see module docstring)."""
    human_gap = np.linalg.norm(human[:, 1:] - human[:, :1], axis=-1)
    robot_gap = np.linalg.norm(robot[:, 1:] - robot[:, :1], axis=-1)
    ok = np.isfinite(human_gap)
    pinched = ok & (human_gap < PINCH_HUMAN)
    near = ok & (human_gap < PINCH_CONSIDERED)
    return {
        "pinch_frames": int(pinched.sum()),
        "pinch_success_rate": float((robot_gap[pinched] < PINCH_ROBOT).mean())
        if pinched.any()
        else None,
        "pinch_distance_error_mm": float(np.abs(robot_gap[near] - human_gap[near]).mean() * 1000)
        if near.any()
        else None,
    }


def jerk(qpos: np.ndarray, sequence: np.ndarray | None, fps: float) -> np.ndarray:
    """|third difference| * fps^3 of every joint within continuous sequences (rad/s^3), flat."""
    if len(qpos) < 4:
        return np.zeros(0)
    d3 = np.diff(qpos, n=3, axis=0) * fps**3
    if sequence is not None:
        same = sequence[3:] == sequence[:-3]
        d3 = d3[same]
    return np.abs(d3).ravel()


def metrics(
    result: SequenceResult, human_tips: np.ndarray, sequence=None, fps: float = 30.0
) -> dict:
    """The metric block of one method on one input set."""
    err = fingertip_errors_mm(result)
    j = jerk(result.qpos, sequence, fps)
    lat = result.latency_us[np.isfinite(result.latency_us)]
    out = {
        "frames": len(result.qpos),
        "mean_fingertip_error_mm": float(err.mean()) if err.size else None,
        "p95_fingertip_error_mm": float(np.percentile(err, 95)) if err.size else None,
        "per_finger_mean_error_mm": err.mean(axis=0).round(3).tolist() if err.size else None,
        "joint_limit_violations": int(result.raw_violations),
        "mean_jerk": float(j.mean()) if j.size else None,
        "p95_jerk": float(np.percentile(j, 95)) if j.size else None,
        "latency_us_per_frame": float(np.median(lat)) if lat.size else None,
    }
    out.update(pinch_stats(human_tips, result.fingertips_robot))
    return out


# --- canonical poses ---------------------------------------------------------------------------


def canonical_study(retargeters: dict[str, HandRetargeter], side: str, shape=None) -> list[dict]:
    """For each canonical pose and method: do the intended fingers reach their target, do the
    uninvolved ones move (vs the same method's output for the open hand)?"""
    from humdex.retarget.hand import human_hand as hh
    from humdex.retarget.hand.keypoints import fingertips_in_wrist, keypoints_in_wrist
    from humdex.retarget.hand.optimizer import finger_scales

    shape = shape or hh.HandShape()
    points_of = RobotHandPoints(side)
    scale = finger_scales(side)
    poses = {
        p.name: hh.keypoints(hh.canonical_pose(p.name, shape), shape, side)
        for p in hh.CANONICAL_POSES
    }
    rows = []
    outputs: dict[str, dict[str, np.ndarray]] = {m: {} for m in retargeters}
    for method, rt in retargeters.items():
        for name, kp in poses.items():
            rt.reset()
            outputs[method][name] = rt(fingertips_in_wrist(kp, "mediapipe21", side))
    for spec in hh.CANONICAL_POSES:
        human_tips = fingertips_in_wrist(poses[spec.name], "mediapipe21", side)
        uninvolved = [f for f in range(5) if f not in spec.moved] if spec.moved else []
        for method in retargeters:
            q = outputs[method][spec.name]
            links = points_of(q)
            tips = links[:, 4]
            if spec.contact is not None:
                finger, point = spec.contact
                robot_gap = float(np.linalg.norm(tips[0] - links[finger, point + 1]))
                human_kp = keypoints_in_wrist(poses[spec.name], "mediapipe21", side)
                human_gap = float(
                    np.linalg.norm(human_kp[4] - human_kp[hh.FINGER_KEYPOINTS[finger][point]])
                )
                reached = robot_gap < CONTACT_REACHED[point]
                detail = f"gap {robot_gap * 1000:.1f} mm (human {human_gap * 1000:.1f})"
            else:
                err = np.linalg.norm(tips - human_tips * scale[:, None], axis=-1)
                moved = list(spec.moved) or list(range(5))
                reached = bool(err[moved].max() < TIP_REACHED)
                detail = f"max tip error {err[moved].max() * 1000:.1f} mm"
            delta = np.abs(q.reshape(5, 4) - outputs[method]["open"].reshape(5, 4)).max(axis=1)
            worst = float(delta[uninvolved].max()) if uninvolved else 0.0
            rows.append(
                {
                    "pose": spec.name,
                    "method": method,
                    "intended": [hh.FINGERS[f] for f in (spec.moved or range(5))],
                    "reached": bool(reached),
                    "detail": detail,
                    "uninvolved": [hh.FINGERS[f] for f in uninvolved],
                    "uninvolved_max_joint_change_rad": round(worst, 4),
                    "uninvolved_moved": bool(worst > UNINVOLVED_MOVED),
                    "qpos": q.round(5).tolist(),
                }
            )
    return rows


class RobotHandPoints:
    """Joint origins and tip of every robot finger (5, 5, 3), palm frame, from the MuJoCo model.

    For drawing and for contacts other than fingertip ones (a touch on a finger's DIP), which the
    fast kinematics do not expose; the palm body is expressed in the model's world frame.
    """

    def __init__(self, side: str):
        import mujoco

        from humdex.assets.wuji import wuji_hand_model

        self._mj = mujoco
        self.model = wuji_hand_model(side, actuators=False)
        self.data = mujoco.MjData(self.model)
        joints = [f"{side}_finger{f}_joint{j}" for f in range(1, 6) for j in range(1, 5)]
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in joints])
        self._bodies = np.array(
            [
                [self.model.body(f"{side}_finger{f}_link{k}").id for k in range(1, 5)]
                for f in range(1, 6)
            ]
        )
        self._sites = np.array([self.model.site(f"{side}_finger{f}_tip").id for f in range(1, 6)])
        self._palm = self.model.body(f"{side}_palm_link").id

    def __call__(self, q: np.ndarray) -> np.ndarray:
        self.data.qpos[self._qadr] = np.asarray(q, dtype=float)
        self._mj.mj_kinematics(self.model, self.data)
        origin = self.data.xpos[self._palm]
        rot = self.data.xmat[self._palm].reshape(3, 3)
        points = np.concatenate(
            [self.data.xpos[self._bodies], self.data.site_xpos[self._sites][:, None]], axis=1
        )
        return (points - origin) @ rot


def table_markdown(rows: list[dict]) -> str:
    lines = [
        "| pose | method | intended fingers | reached | detail | uninvolved fingers | "
        "max change (rad) | unwanted coupling |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['pose']} | {r['method']} | {', '.join(r['intended'])} | {'yes' if r['reached'] else 'no'} "
            f"| {r['detail']} | {', '.join(r['uninvolved']) or '-'} | {r['uninvolved_max_joint_change_rad']:.3f} "
            f"| {'yes' if r['uninvolved_moved'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


# --- the report --------------------------------------------------------------------------------


def heldout_sequences(frames: int, side: str, seed: int):
    """Generated continuous sequences (random motion and contacts) never seen in training."""
    from humdex.retarget.hand import dataset as ds
    from humdex.retarget.hand.keypoints import fingertips_in_wrist

    mix = {"motion": 0.6, "contact": 0.4}  # continuous kinds only: jerk needs sequences
    human = ds.generate_human(frames, side, np.random.default_rng(seed), mix=mix)
    return fingertips_in_wrist(human.keypoints, "mediapipe21", side), human.sequence


def real_recording(side: str, shared_root: Path | None) -> np.ndarray | None:
    """Fingertips (T, 5, 3) of the real MediaPipe recording (mirrored for a left hand), or None."""
    from humdex.retarget.hand.keypoints import fingertips_in_wrist

    if shared_root is None:
        return None
    path = shared_root.joinpath(*REAL_RECORDING)
    if not path.is_file():
        return None
    points = np.load(path, allow_pickle=False)
    if side == "left":
        points = points * np.array([1.0, -1.0, 1.0])  # the mirror image is a left hand
    return fingertips_in_wrist(points, "mediapipe21", side)


def evaluate(
    model: str | Path | None,
    side: str,
    out_dir: str | Path,
    heldout_frames: int = 2000,
    seed: int = 1000,
    shared_root: Path | None = None,
    render: bool = True,
    progress: bool = True,
) -> dict:
    """Write metrics.json, table.md and PNGs to `out_dir`; return the metrics."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    methods = {m: make_retargeter(m, side, model) for m in METHODS}
    sets: dict[str, tuple[np.ndarray, np.ndarray | None]] = {}
    real = real_recording(side, shared_root)
    if real is not None:
        sets["real_recording"] = (real, None)
    sets["heldout_generated"] = heldout_sequences(heldout_frames, side, seed)
    report: dict = {
        "side": side,
        "model": str(model) if model else str(default_model_path(side)),
        "sets": {},
        "definitions": {
            "pinch_human_m": PINCH_HUMAN,
            "pinch_robot_m": PINCH_ROBOT,
            "pinch_considered_m": PINCH_CONSIDERED,
            "fps": 30.0,
            "optimizer_mode": "run time (smoothness to the previous frame)",
        },
    }
    results: dict[str, dict[str, SequenceResult]] = {}
    for name, (tips, seq) in sets.items():
        report["sets"][name] = {}
        results[name] = {}
        for method, rt in methods.items():
            res = retarget_sequence(rt, tips, seq, progress)
            results[name][method] = res
            report["sets"][name][method] = metrics(res, tips, seq)
    rows = canonical_study(methods, side)
    report["canonical"] = [{k: v for k, v in r.items() if k != "qpos"} for r in rows]
    for method in METHODS:
        mine = [r for r in rows if r["method"] == method]
        report[f"canonical_reached_{method}"] = sum(r["reached"] for r in mine) / len(mine)
        report[f"canonical_coupling_{method}"] = sum(r["uninvolved_moved"] for r in mine)
    (out / "metrics.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "table.md").write_text(_markdown(report, rows))
    if render:
        from humdex.viz.hand_render import render_canonical, render_trajectories

        render_canonical(rows, side, out)
        first = next(iter(results))
        render_trajectories(
            {m: r.qpos for m, r in results[first].items()}, out / f"joints_{first}.png"
        )
    return report


def _markdown(report: dict, rows: list[dict]) -> str:
    parts = [f"# Hand retargeting: learned (mlp) vs optimizer (opt), {report['side']} hand\n"]
    keys = [
        "mean_fingertip_error_mm",
        "p95_fingertip_error_mm",
        "pinch_success_rate",
        "pinch_frames",
        "pinch_distance_error_mm",
        "joint_limit_violations",
        "mean_jerk",
        "latency_us_per_frame",
    ]
    for name, block in report["sets"].items():
        parts.append(
            f"\n## {name}\n\n| metric | " + " | ".join(block) + " |\n|---|" + "---|" * len(block)
        )
        for k in keys:
            cells = []
            for m in block:
                v = block[m].get(k)
                cells.append("-" if v is None else (f"{v:.3f}" if isinstance(v, float) else str(v)))
            parts.append(f"| {k} | " + " | ".join(cells) + " |")
    parts.append("\n## Canonical poses (reference hand)\n\n" + table_markdown(rows))
    return "\n".join(parts) + "\n"
