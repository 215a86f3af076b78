"""Benchmark of the simulated robot (issue targets), printing ONE JSON line.

- tracking: the three TWIST2 reference motions, hands mounted, policy mode: fell, mean joint
  error (target <= 0.08 rad), root height error; with the robot's defaults (Euler integrator,
  TWIST2's PD evaluated by MuJoCo) and with the previous configuration (`tracking_previous_config`:
  Menagerie's implicitfast integrator, the PD in NumPy before each 1 ms step) for comparison;
- headless speed: `humdex sim --fast` equivalent (SimLoop on a real redis-server, hands, no
  camera) as real-time factor (target >= 8), with the bare policy loop (no hands, no bus)
  measured in the same run as the baseline and their ratio; also as CPU-time factor (robot
  time / CPU seconds of the robot's thread: on a shared machine wall time mostly measures the
  other processes), on the in-process bus, with unchained ticks (`unchained_ticks_*`: state
  publish and next command read as two round trips, `chained_ticks_speedup`) and in the previous
  configuration on Redis (`previous_config_*`: implicitfast, NumPy PD, unchained;
  `speedup_vs_previous_config`); all
  variants interleaved in 0.5 s chunks, their order rotated each round (medians), so that they
  see the same load;
- camera: achieved frame rate at a ZMQ subscriber while physics runs paced, per resolution;
- Redis round trip inside one tick: client writes a command, the robot reads and applies it,
  publishes its state, the client reads it back (p50 / p99, target p99 <= 5 ms; the physics
  step of the tick is timed separately and excluded), and the same including the physics step.

- `--motions DIR`: track every reference motion (.npz: fps, root_pos, root_rot_xyzw, dof_pos) in
  DIR instead of the three shared ones; `--hands-ablation` adds, per motion, the robot without
  hands, with the sim wrist gains, and with the hands at 1% of their mass (what of the hands
  costs tracking: their weight, or their mounting and gains).
- `--twist2-model CHECKOUT`: also track each motion on TWIST2's own sim2sim model
  (`assets/g1/g1_sim2sim_29dof.xml` of a local TWIST2 checkout, as its sim2sim.sh runs it: no
  hands, its PGS solver, armatures, mesh collisions and floor friction) under the same PD and
  policy loop, beside humdex's robot without hands (`tracking_twist2_model`): whether a motion
  tracks worse because of humdex's model or because of the policy.

Usage: python bench/sim.py [--quick] [--only SECTION ...] [--no-pin] [--motions DIR] [--hands-ablation]
                          [--twist2-model TWIST2_CHECKOUT]
  (needs redis-server and ../shared/assets or a fetched policy)
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import free_port, pin_one_core, start_redis

ROOT = Path(__file__).resolve().parents[1]
SHARED_ASSETS = ROOT.parent / "shared" / "assets"
if "HUMDEX_ASSET_DIR" not in os.environ and SHARED_ASSETS.is_dir():
    os.environ["HUMDEX_ASSET_DIR"] = str(SHARED_ASSETS)
os.environ.setdefault("MUJOCO_GL", "egl")
SECTIONS = ("tracking", "headless", "camera", "roundtrip")
MOTIONS = ("0807_yanjie_walk_001.npz", "0807_yanjie_walk_006.npz", "accad_A3___Swing_t2.npz")


def previous_config(robot):
    """The robot's physics as configured before the Euler/native-PD change (implicitfast, PD in NumPy).

    Not undone: the unused accelerometers are gone from the model (~2-3% of a step), so the
    previous code was that much slower than this variant; run the older tree's bench for it."""
    import mujoco

    robot.model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return robot


def make_robot(
    previous: bool = False,
    hands: bool = True,
    wrist_gains: str = "auto",
    hand_mass_scale: float = 1.0,
):
    from humdex.robots.sim import SimRobot

    robot = SimRobot(
        mode="policy",
        hands=hands,
        camera=False,
        pd="python" if previous else "native",
        wrist_gains=wrist_gains,
    )
    if hand_mass_scale != 1.0:
        scale_hand_mass(robot, hand_mass_scale)
    return previous_config(robot) if previous else robot


def scale_hand_mass(robot, scale: float) -> None:
    """Scale the mass and inertia of every body mounted below the wrist-yaw links (the hands),
    keeping their geometry and mounting: separates the hands' weight from the rest of them."""
    import mujoco

    m = robot.model
    for side in ("left", "right"):
        wrist = m.body(f"{side}_wrist_yaw_link").id
        for b in range(m.nbody):
            parent = m.body_parentid[b]
            while parent > 0 and parent != wrist:
                parent = m.body_parentid[parent]
            if parent == wrist:
                m.body_mass[b] *= scale
                m.body_inertia[b] *= scale
    mujoco.mj_setConst(m, robot.data)


@contextlib.contextmanager
def twist2_model(xml: Path):
    """SimRobot built inside this block runs on TWIST2's sim2sim XML instead of humdex's model
    (its G1 has no hands: use hands=False)."""
    import mujoco

    import humdex.robots.g1_model as g1_model

    original = g1_model.load_g1_sim_model
    g1_model.load_g1_sim_model = lambda hands=False, camera=False: mujoco.MjModel.from_xml_path(
        str(xml)
    )
    try:
        yield
    finally:
        g1_model.load_g1_sim_model = original


def motion_files(directory: Path | None) -> list[Path]:
    """The reference motions to track: every .npz in `directory`, else the three shared ones."""
    if directory is None:
        return [SHARED_ASSETS / "twist2" / name for name in MOTIONS]
    return sorted(Path(directory).glob("*.npz"))


def bench_tracking(
    seconds: float, previous: bool = False, motions: list[Path] | None = None, **robot
) -> dict:
    from humdex.bus.inprocess import InProcessBus
    from humdex.robots.replay import replay

    out = {}
    for path in motions or motion_files(None):
        report = replay(make_robot(previous, **robot), InProcessBus(), path, seconds=seconds)
        out[path.stem] = {
            "fell": report.fell,
            "mean_joint_error_rad": round(report.mean_joint_error_rad, 4),
            "mean_root_z_error_m": round(report.mean_root_z_error_m, 4),
            "seconds": report.seconds,
        }
    return out


#: what the hands add, one factor at a time: their mounting (geometry, the wrist's real-robot
#: gains), their mass, or both (the default robot)
HAND_VARIANTS = {
    "no_hands": {"hands": False},
    "no_hands_real_wrist_gains": {"hands": False, "wrist_gains": "real"},
    "hands_sim_wrist_gains": {"hands": True, "wrist_gains": "sim"},
    "hands_1pct_mass": {"hands": True, "hand_mass_scale": 0.01},
}


def bench_headless(url: str, seconds: float, chunk_s: float = 0.5) -> dict:
    """Real-time factors of the headless robot, the variants interleaved chunk by chunk.

    On a shared machine the load changes from second to second: running each variant for its
    whole duration in turn would compare different loads. Each round runs `chunk_s` of robot time
    of every variant back to back; the factor is chunk_s over the median chunk time (wall, and
    CPU time of this thread, which the other processes inflate far less).
    """
    from humdex.bus.inprocess import InProcessBus
    from humdex.bus.redis_bus import RedisBus
    from humdex.robots.sim_process import SimLoop

    bare = make_robot(hands=False)
    ticks = round(chunk_s / bare.control_dt)

    def bare_chunk():
        for _ in range(ticks):
            bare.step()

    def loop_chunk(loop, chained=True):
        # a before_tick callback makes SimLoop read each command at its own tick's start: two
        # bus round trips per tick instead of one (see SimLoop.run)
        hook = None if chained else (lambda k: None)
        return lambda: loop.run(seconds=chunk_s, fast=True, before_tick=hook)

    redis_robot = make_robot()
    variants = {
        "bare": bare_chunk,
        "redis": loop_chunk(SimLoop(redis_robot, RedisBus.from_url(url))),
        "inprocess": loop_chunk(SimLoop(make_robot(), InProcessBus())),
        "redis_unchained": loop_chunk(SimLoop(make_robot(), RedisBus.from_url(url)), chained=False),
        "redis_previous": loop_chunk(
            SimLoop(make_robot(previous=True), RedisBus.from_url(url)), chained=False
        ),
    }
    wall = {name: [] for name in variants}
    cpu = {name: [] for name in variants}
    names = list(variants)
    for round_no in range(max(3, round(seconds / chunk_s))):
        # rotate the order each round: the chunk after another kind (say, one without bus
        # traffic, after which redis-server's core has gone idle) must not always be the same
        shift = round_no % len(names)
        for name in names[shift:] + names[:shift]:
            run_chunk = variants[name]
            w, c = time.perf_counter(), time.thread_time()
            run_chunk()
            cpu[name].append(time.thread_time() - c)
            wall[name].append(time.perf_counter() - w)
    rtf = {name: chunk_s / float(np.median(v)) for name, v in wall.items()}
    cpu_rtf = {name: chunk_s / float(np.median(v)) for name, v in cpu.items()}
    policy = np.array(redis_robot.policy_ms)
    return {
        "headless_fast_rtf": round(rtf["redis"], 2),
        "headless_fast_cpu_rtf": round(cpu_rtf["redis"], 2),
        "bare_policy_loop_rtf": round(rtf["bare"], 2),
        "bare_policy_loop_cpu_rtf": round(cpu_rtf["bare"], 2),
        "headless_vs_bare_ratio": round(rtf["redis"] / rtf["bare"], 3),
        "headless_fast_inprocess_bus_rtf": round(rtf["inprocess"], 2),
        "headless_fast_inprocess_bus_cpu_rtf": round(cpu_rtf["inprocess"], 2),
        "unchained_ticks_headless_fast_rtf": round(rtf["redis_unchained"], 2),
        "unchained_ticks_headless_fast_cpu_rtf": round(cpu_rtf["redis_unchained"], 2),
        "chained_ticks_speedup": round(rtf["redis"] / rtf["redis_unchained"], 3),
        "chained_ticks_cpu_speedup": round(cpu_rtf["redis"] / cpu_rtf["redis_unchained"], 3),
        "previous_config_headless_fast_rtf": round(rtf["redis_previous"], 2),
        "previous_config_headless_fast_cpu_rtf": round(cpu_rtf["redis_previous"], 2),
        "speedup_vs_previous_config": round(rtf["redis"] / rtf["redis_previous"], 3),
        "cpu_speedup_vs_previous_config": round(cpu_rtf["redis"] / cpu_rtf["redis_previous"], 3),
        "policy_ms_p50": round(float(np.percentile(policy, 50)), 3),
        "policy_ms_p99": round(float(np.percentile(policy, 99)), 3),
    }


def bench_camera(url: str, resolutions: list[tuple[int, int]], seconds: float) -> dict:
    from humdex.bus.camera import CameraSubscriber
    from humdex.bus.redis_bus import RedisBus
    from humdex.robots.sim import SimRobot
    from humdex.robots.sim_camera import CameraSpec, CameraStream
    from humdex.robots.sim_process import SimLoop

    out = {}
    for w, h in resolutions:
        robot = SimRobot(mode="policy", hands=True, camera=True)
        port = free_port()
        stream = CameraStream(robot.model.nq, True, CameraSpec(w, h, 30), f"tcp://127.0.0.1:{port}")
        sub = CameraSubscriber(f"tcp://127.0.0.1:{port}", conflate=False)
        loop = SimLoop(robot, RedisBus.from_url(url), camera=stream)
        received = []

        def before_tick(k, sub=sub, received=received):
            while (frame := sub.receive(timeout_s=0)) is not None:
                received.append(frame.t_mono)

        loop.run(seconds=1.0, fast=False, before_tick=before_tick)  # warm up, subscription joins
        received.clear()
        stats = loop.run(seconds=seconds, fast=False, before_tick=before_tick)
        cam = stream.stats()
        stream.close()
        sub.close()
        rate = (len(received) - 1) / (received[-1] - received[0]) if len(received) > 1 else 0.0
        out[f"{w}x{h}"] = {
            "received_hz": round(rate, 1),
            "render_ms": round(cam["camera_render_ms"], 1),
            "encode_ms": round(cam["camera_encode_ms"], 1),
            "physics_rtf_while_streaming": round(stats.sim_s / stats.wall_s, 3),
        }
        loop.stats = type(loop.stats)()
    keeps = [r for r, v in out.items() if v["received_hz"] >= 28.5]
    return {"camera": out, "camera_keeps_30hz": keeps}


def bench_roundtrip(url: str, ticks: int) -> dict:
    from humdex.bus.redis_bus import RedisBus
    from humdex.frames import RobotCommand
    from humdex.robots import twist2 as tw
    from humdex.robots.sim import SimRobot
    from humdex.robots.sim_process import SimLoop

    robot = SimRobot(mode="policy", hands=True, camera=False)
    loop = SimLoop(robot, RedisBus.from_url(url))
    client = RedisBus.from_url(url)
    step_ms = []
    physics_step = robot.step

    def timed_step():  # the physics part of the tick, subtracted for the bus-only round trip
        t = time.perf_counter()
        physics_step()
        step_ms.append((time.perf_counter() - t) * 1e3)

    robot.step = timed_step
    total, applied = [], 0
    for k in range(ticks):
        cmd = tw.IDLE_COMMAND.copy()
        cmd[6 + 18] = 1.2 + 0.1 * np.sin(k / 10)  # a distinct elbow target each tick
        t0 = time.perf_counter()
        client.publish_command(RobotCommand(time.time(), cmd))
        loop.tick()
        state = client.read_state()
        total.append((time.perf_counter() - t0) * 1e3)
        applied += int(state is not None and robot.body_command[6 + 18] == cmd[6 + 18])
    total, step = np.array(total[10:]), np.array(step_ms[10:])
    bus = total - step
    return {
        "redis_roundtrip_ms_p50": round(float(np.percentile(bus, 50)), 3),
        "redis_roundtrip_ms_p99": round(float(np.percentile(bus, 99)), 3),
        "tick_with_physics_roundtrip_ms_p50": round(float(np.percentile(total, 50)), 3),
        "tick_with_physics_roundtrip_ms_p99": round(float(np.percentile(total, 99)), 3),
        "redis_roundtrip_applied_fraction": applied / ticks,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="shorter runs (a smoke test of the bench)"
    )
    parser.add_argument(
        "--only",
        choices=SECTIONS,
        action="append",
        help="run only this section (repeatable); default: all",
    )
    parser.add_argument(
        "--motions",
        type=Path,
        default=None,
        help="track every .npz reference motion in this folder (default: the three shared ones)",
    )
    parser.add_argument(
        "--hands-ablation",
        action="store_true",
        help="also track each motion without hands, with the sim wrist gains and with 1%% hand mass",
    )
    parser.add_argument(
        "--twist2-model",
        type=Path,
        default=None,
        metavar="CHECKOUT",
        help="also track on TWIST2's own sim2sim model from this local TWIST2 checkout",
    )
    parser.add_argument(
        "--pin",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="pin the bench and its redis-server to one core (default: the project's "
        "'one core of this machine'; on a loaded machine this can be slower)",
    )
    args = parser.parse_args()
    sections = args.only or SECTIONS
    twist2_xml = None
    if args.twist2_model is not None:
        twist2_xml = args.twist2_model / "assets" / "g1" / "g1_sim2sim_29dof.xml"
        if not twist2_xml.is_file():
            print(f"sim: error: {twist2_xml} not found: pass a TWIST2 checkout", file=sys.stderr)
            return 2
    sys.path.insert(0, str(ROOT / "src"))
    # Pinned before redis-server starts, which inherits the core: a round trip to a server on the
    # other core has to wake that core (~200 us on this VM when it idles), on the same core not.
    pinned_core = pin_one_core() if args.pin else None
    workdir = tempfile.mkdtemp(prefix="humdex-bench-")
    redis_proc, url = start_redis(workdir)
    try:
        result = {
            "bench": "sim",
            "machine_note": "CPU only, MuJoCo EGL/llvmpipe rendering",
            "bench_nice": os.getpriority(os.PRIO_PROCESS, 0),
            "redis_server_nice": os.getpriority(os.PRIO_PROCESS, redis_proc.pid),
            "load_average_1min_start": round(os.getloadavg()[0], 2),
            "cpu_count": os.cpu_count(),
            "pinned_core": pinned_core,
        }
        tracking_s = 5.0 if args.quick else 20.0
        if "tracking" in sections:
            motions = motion_files(args.motions)
            result["tracking"] = bench_tracking(tracking_s, motions=motions)
            if args.hands_ablation:
                result["tracking_hands"] = {
                    name: bench_tracking(tracking_s, motions=motions, **variant)
                    for name, variant in HAND_VARIANTS.items()
                }
            else:
                result["tracking_previous_config"] = bench_tracking(
                    tracking_s, previous=True, motions=motions
                )
            if twist2_xml is not None:
                with twist2_model(twist2_xml):
                    theirs = bench_tracking(tracking_s, motions=motions, hands=False)
                result["tracking_twist2_model"] = {
                    "twist2_sim2sim_xml": theirs,
                    "humdex_no_hands": bench_tracking(tracking_s, motions=motions, hands=False),
                }
        if "headless" in sections:
            result.update(bench_headless(url, 3.0 if args.quick else 10.0))
        if "camera" in sections:
            result.update(bench_camera(url, [(640, 480), (320, 240)], 2.0 if args.quick else 5.0))
        if "roundtrip" in sections:
            result.update(bench_roundtrip(url, 100 if args.quick else 500))
        result["load_average_1min_end"] = round(os.getloadavg()[0], 2)
    finally:
        redis_proc.kill()
        redis_proc.wait()
        shutil.rmtree(workdir, ignore_errors=True)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
