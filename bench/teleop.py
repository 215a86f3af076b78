"""Benchmark of live teleoperation; prints ONE JSON line.

Sections (durations are options; the defaults are the project's targets):
- loop: the 100 Hz loop with body IK and both hands for --loop-seconds (default 60), once with
  the bare MLP hands (`loop`, the project's target) and once with teleop's default `mlp_pinch`
  (`loop_mlp_pinch`: the pinch closure on pinching hands): tick-start jitter and missed ticks of
  the grid ticks, and the latency from a body frame's *receive* time (stamped by the source when
  it delivers the frame) to the end of the publish that carried its retargeted command. The
  metric is unchanged from the polling loop: the wait between arrival and retargeting stays in
  it. What changed is the loop: it is event-driven (woken by the source, it retargets and
  publishes a fresh frame at once; the grid ticks still publish every period). The same loop in
  polling mode (frames picked up only at grid ticks, phase-locked to arrive just before one) is
  measured for --baseline-seconds in the same run (`loop_polling_mlp`), and so is a bare loop
  without retargeting (`loop_baseline_bare`); ratios against both are in `loop`. `tick_ms` is
  the in-tick processing time alone. The 1-minute load average at start and end says how busy
  the machine was (other processes evict the loop's caches while it sleeps: the same body IK
  costs ~0.35 ms back to back and ~0.8 ms of CPU time per tick under load). Missed ticks are
  set against machine stalls: while the loops run, an idle probe process per core logs every
  4 ms wait that took over 9 ms; `missed_ticks_outside_machine_stalls` counts the missed ticks
  no probe saw a stall around (on a virtual machine whose CPUs the host deschedules for tens of
  ms, a stall stops every process alike, and no schedule can keep a deadline through it), and
  so are latencies: `latency_ms_outside_machine_stalls` leaves out the frames whose way from
  receive to publish a stall touched (`frames_in_machine_stalls` of them);
- vmc: a receiver process under --vmc-rate bundles/s (SlimeVR's 200) for --vmc-seconds, with a
  consumer reading frames at 100 Hz: its CPU use as % of one core, against the same process
  with no traffic;
- drills: 10,000 random/truncated datagrams at the VMC port; Redis killed and restarted mid-run
  (recovery time); the body source silenced for 2 s (hold, idle, smooth resume);
- e2e: the physics robot in simulated time (`run_fast`) driven by the synthetic operator and the
  two reference BVH clips: fall, mean joint tracking error.

    python bench/teleop.py [--loop-seconds 60] [--vmc-seconds 10] [--e2e-seconds 20]
                           [--realtime-priority 10] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import MachineStallProbe, free_port, start_redis

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
if "HUMDEX_ASSET_DIR" not in os.environ and (SHARED / "assets").is_dir():
    os.environ["HUMDEX_ASSET_DIR"] = str(SHARED / "assets")


def _hand_stages(method: str = "mlp"):
    """MLP hands, bare (`mlp`) or with the pinch closure (`mlp_pinch`, teleop's default): a
    shipped/trained model if there is one, else an untrained network of the same size (identical
    cost, timing only), falling back to the optimizer without torch."""
    from humdex.teleop.retargeting import HandStage, _shipped_model, build_hand_stages

    if all(_shipped_model(s) for s in ("left", "right")):
        return build_hand_stages(method)[0], f"{method} (shipped model)"
    try:
        import torch

        from humdex.retarget.hand.kinematics import WujiHandKinematics
        from humdex.retarget.hand.mlp import (
            MLPConfig,
            MLPRetargeter,
            PinchRefinedMLP,
            save,
            torch_model,
        )
    except ImportError:
        return build_hand_stages("optimizer")[0], "optimizer (torch missing for the MLP)"
    torch.manual_seed(0)
    stages = {}
    tmp = Path(tempfile.mkdtemp())
    for side in ("left", "right"):
        lo, hi = WujiHandKinematics(side).joint_limits
        cfg = MLPConfig(side=side, joint_lower=lo.tolist(), joint_upper=hi.tolist())
        model = torch_model(cfg).eval()
        net = MLPRetargeter.from_file(save(model, cfg, tmp / f"{side}.st"))
        stages[side] = HandStage(side, PinchRefinedMLP(net) if method == "mlp_pinch" else net)
    return stages, f"{method} (untrained weights: same cost, timing only)"


def bench_loop(
    seconds: float,
    with_retargeting: bool,
    rt_priority: int | None = None,
    hand_method: str = "mlp",
    event_driven: bool = True,
) -> dict:
    from humdex.bus.inprocess import InProcessBus
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.realtime import realtime_scheduling
    from humdex.runtime.command import IDLE_BODY
    from humdex.teleop.loop import LoopConfig
    from humdex.teleop.retargeting import BodyStage
    from humdex.teleop.session import build_loop

    op = SyntheticOperator(rate_hz=100.0)
    if with_retargeting:
        body = BodyStage()
        body.calibrate(op.frame_at(1.0))
        hands, hands_desc = _hand_stages(hand_method)
    else:
        body, hands, hands_desc = (lambda f: IDLE_BODY), {}, "none"
    loop = build_loop(
        op,
        op.hands,
        body,
        hands,
        InProcessBus(),
        LoopConfig(
            rate_hz=100.0,
            auto_follow=True,
            realtime_priority=rt_priority,
            event_driven=event_driven,
        ),
    )
    with realtime_scheduling(rt_priority):  # before the source starts: its thread inherits it
        op.start()
        try:
            s = loop.run(seconds=seconds)
        finally:
            op.stop()
    # for MachineStallProbe.attribute once the probe has stopped (removed before printing)
    span = (
        list(loop.stats.missed_events),
        loop.scheduler.period,
        loop.stats.started,
        loop.stats.ended,
        np.asarray(loop.stats.latency_body_received),
        np.asarray(loop.stats.latency_body),
    )
    return {
        "hands": hands_desc,
        "event_driven": event_driven,
        "ticks": s["ticks"],
        "event_ticks": s["event_ticks"],
        "rate_hz": s["rate_hz"],
        "missed_ticks": s["missed_ticks"],
        "missed_tick_events": s["missed_tick_events"],
        "_span": span,
        "jitter_ms": s["jitter_ms"],
        "latency_ms": s["latency_ms"],
        "hand_latency_ms": s["hand_latency_ms"],
        "tick_ms": s["tick_ms"],
        "phase_ms": s["phase_ms"],
        "phase_locked": s["phase_locked"],
        "realtime_priority": s["realtime_priority"],
    }


_RECEIVER = """
import json, sys, time
from humdex.mocap.vmc import VmcSource
src = VmcSource('127.0.0.1', int(sys.argv[1])).start()
print('ready', flush=True)
warm, window = float(sys.argv[2]), float(sys.argv[3])

def consume(seconds):  # a consumer reading frames at the loop's 100 Hz, as teleop does
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        src.latest()
        time.sleep(0.01)

consume(warm)
c0, w0, n0 = time.process_time(), time.monotonic(), src.datagrams
consume(window)
c1, w1, n1 = time.process_time(), time.monotonic(), src.datagrams
src.stop()
print(json.dumps({'cpu_pct': 100 * (c1 - c0) / (w1 - w0), 'datagrams': n1 - n0,
                  'frames': src.health.received, 'malformed': src.health.malformed}), flush=True)
"""


def bench_vmc(seconds: float, rate: float) -> dict:
    sys.path.insert(0, str(ROOT / "tests"))
    from humdex.mocap.body_model import Skeleton
    from humdex.mocap.synthetic import PROGRAM_SECONDS, body_locals
    from test_vmc import slimevr_bundle

    sk = Skeleton.from_height(1.75)
    bundles = [slimevr_bundle(*body_locals(t, sk), t) for t in np.arange(0, PROGRAM_SECONDS, 0.05)]

    def run(send: bool) -> dict:
        port = free_port(socket.SOCK_DGRAM)
        proc = subprocess.Popen(
            [sys.executable, "-c", _RECEIVER, str(port), "0.5", str(seconds)],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert proc.stdout.readline().strip() == "ready"
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        start = time.monotonic()
        k = 0
        while time.monotonic() - start < seconds + 0.7:
            if send:
                tx.sendto(bundles[k % len(bundles)], ("127.0.0.1", port))
            k += 1
            delay = start + k / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        tx.close()
        out = json.loads(proc.stdout.readline())
        proc.wait(10)
        return out

    idle, busy = run(False), run(True)
    return {
        "bundles_per_s": round(busy["datagrams"] / seconds, 1),
        "cpu_pct": round(busy["cpu_pct"], 2),
        "idle_cpu_pct": round(idle["cpu_pct"], 2),
        "cpu_pct_over_idle": round(busy["cpu_pct"] - idle["cpu_pct"], 2),
        "malformed": busy["malformed"],
    }


def drill_garbage(n: int = 10_000) -> dict:
    sys.path.insert(0, str(ROOT / "tests"))
    from humdex.mocap.body_model import Skeleton
    from humdex.mocap.synthetic import body_locals
    from humdex.mocap.vmc import VmcSource
    from test_vmc import slimevr_bundle

    sk = Skeleton.from_height(1.75)
    good = slimevr_bundle(*body_locals(9.0, sk), 0.0)
    src = VmcSource("127.0.0.1", 0, skeleton=sk).start()
    rng = np.random.default_rng(0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for sent, i in enumerate(range(n), start=1):
        if i % 2:
            data = good[: int(rng.integers(1, len(good)))]
        else:
            data = rng.integers(0, 256, int(rng.integers(1, 1400)), dtype=np.uint8).tobytes()
        tx.sendto(data, src.address)
        if sent % 100 == 0:  # flow control: let the receiver drain, so the kernel drops none
            deadline = time.monotonic() + 2
            while src.datagrams < sent and time.monotonic() < deadline:
                time.sleep(0.0005)
    tx.sendto(good, src.address)
    deadline = time.monotonic() + 10
    while src.datagrams < n + 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    tx.close()
    alive = src._thread.is_alive()
    src.stop()
    return {
        "sent": n + 1,
        "seen": src.datagrams,
        "malformed": src.health.malformed,
        "frames": src.health.received,
        "receiver_alive": alive,
        "good_frame_after": src.latest() is not None,
    }


def drill_redis(seconds: float = 6.0) -> dict:
    exe = shutil.which("redis-server")
    if exe is None:
        return {"skipped": "redis-server not installed"}
    from humdex.bus.redis_bus import RedisBus
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.runtime.command import IDLE_BODY
    from humdex.teleop.loop import LoopConfig
    from humdex.teleop.session import build_loop

    port = free_port()
    workdir = tempfile.mkdtemp()

    def start():
        return start_redis(workdir, port)[0]

    server = start()
    bus = RedisBus.from_url(f"redis://127.0.0.1:{port}/0", timeout_s=0.05)
    op = SyntheticOperator().start()
    loop = build_loop(op, None, lambda f: IDLE_BODY, {}, bus, LoopConfig(auto_follow=True))
    events: dict = {}
    holder = {"server": server}

    def fault_injector():  # in its own thread: the loop must not wait for the drill
        time.sleep(seconds * 0.3)
        holder["server"].kill()
        holder["server"].wait()
        events["kill"] = time.monotonic()
        time.sleep(seconds * 0.25)
        holder["server"] = start()
        events["restart"] = time.monotonic()

    def on_tick(r):
        if "restart" in events and "back" not in events and r.published:
            events["back"] = time.monotonic()

    import threading

    loop.on_tick = on_tick
    injector = threading.Thread(target=fault_injector, daemon=True)
    injector.start()
    try:
        s = loop.run(seconds=seconds)
    finally:
        op.stop()
        injector.join(10)
        holder["server"].kill()
    return {
        "rate_hz": s["rate_hz"],
        "missed_ticks": s["missed_ticks"],
        "bus_down_reports": s["faults"].get("bus_down", 0),
        "outage_s": round(events["restart"] - events["kill"], 3),
        "recovery_s": round(events.get("back", float("inf")) - events["restart"], 3),
    }


def drill_silence() -> dict:
    """Frames stop for 2 s: hold after 100 ms, idle after 500 ms, smooth resume (simulated time)."""
    from humdex.assets import g1_joint_limits
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.teleop.loop import LoopConfig, TeleopLoop
    from humdex.teleop.retargeting import BodyStage
    from humdex.teleop.session import ManualSource

    op = SyntheticOperator()
    body = BodyStage()
    body.calibrate(op.frame_at(1.0))
    src = ManualSource()
    loop = TeleopLoop(
        body_source=src,
        hand_source=None,
        body_retarget=body,
        hand_retarget={},
        publish=lambda c: None,
        joint_limits=g1_joint_limits(),
        config=LoopConfig(auto_follow=True),
    )
    silent = (6.0, 8.0)
    modes, steps = [], []
    prev = None
    for k in range(1100):
        t = k * 0.01
        if not silent[0] <= t < silent[1]:
            f = op.frame_at(t + 4.0)
            f.timestamp = t
            src.push(f, t)
        r = loop.tick(t)
        modes.append((t, r.mode))
        if prev is not None:
            steps.append((t, float(np.max(np.abs(r.command.body[6:] - prev)))))
        prev = r.command.body[6:].copy()

    def first(mode, after):
        return next((t for t, m in modes if t >= after and m == mode), None)

    hold_at, idle_at = first("hold", silent[0]), first("idle", silent[0])
    back_at = first("follow", silent[1])
    resume = [s for t, s in steps if back_at <= t < back_at + 1.0]
    limit = loop.config.safety.body_velocity_limit * 0.01
    return {
        "hold_after_s": round(hold_at - silent[0] + 0.01, 3),
        "idle_after_s": round(idle_at - silent[0] + 0.01, 3),
        "follow_again_after_s": round(back_at - silent[1], 3),
        "max_joint_step_on_resume_rad": round(max(resume), 4),
        "velocity_limit_per_tick_rad": limit,
    }


def bench_e2e(seconds: float) -> dict:
    from humdex.mocap.replay import BvhReplay
    from humdex.mocap.synthetic import SyntheticOperator
    from humdex.teleop.session import run_fast

    out = {}
    op = SyntheticOperator()
    out["synthetic"] = run_fast(op.frame_at, op.hands_at, seconds, op.frame_at(1.0))
    for name in ("cmu_01_01.bvh", "bandai1_bow_active_001.bvh"):
        path = SHARED / "data" / "mocap" / name
        if not path.is_file():
            out[name] = {"skipped": "file absent"}
            continue
        replay = BvhReplay(path)
        m = replay.motion
        times = m.timestamps - m.timestamps[0]

        def frame_at(t, m=m, times=times):
            i = int(np.searchsorted(times, t, side="right")) - 1
            return m.frame(min(max(i, 0), len(m) - 1)) if t <= times[-1] else None

        out[name] = run_fast(frame_at, None, min(seconds, float(times[-1])), replay.rest)
    for v in out.values():
        for k in ("robot_mode_reason", "hands"):
            v.pop(k, None)
    return out


def _section(fn, *args):
    """Run one section; a failure is recorded in the JSON line instead of losing the others."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - a benchmark reports, it does not stop
        return {"error": f"{type(exc).__name__}: {exc}"}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--loop-seconds", type=float, default=60.0)
    p.add_argument("--baseline-seconds", type=float, default=10.0)
    p.add_argument("--vmc-seconds", type=float, default=10.0)
    p.add_argument("--vmc-rate", type=float, default=200.0)
    p.add_argument("--e2e-seconds", type=float, default=20.0)
    p.add_argument(
        "--realtime-priority",
        type=int,
        default=None,
        metavar="N",
        help="run the loop thread under SCHED_FIFO priority N (both loop runs)",
    )
    p.add_argument("--quick", action="store_true", help="short runs (smoke test)")
    a = p.parse_args()
    if a.quick:
        a.loop_seconds, a.baseline_seconds, a.vmc_seconds, a.e2e_seconds = 5, 3, 3, 4
    import torch

    torch.set_num_threads(1)
    result: dict = {"bench": "teleop", "cpu_count": os.cpu_count()}
    result["load_average_1min"] = round(os.getloadavg()[0], 2)
    with MachineStallProbe() as probe:
        base = bench_loop(a.baseline_seconds, False, a.realtime_priority)
        full = bench_loop(a.loop_seconds, True, a.realtime_priority, "mlp")
        pinch = bench_loop(a.loop_seconds, True, a.realtime_priority, "mlp_pinch")
        polling = bench_loop(
            a.baseline_seconds, True, a.realtime_priority, "mlp", event_driven=False
        )
    for lp in (base, full, pinch, polling):
        lp.update(probe.attribute(*lp.pop("_span")))
    result["loop"] = full
    result["loop_mlp_pinch"] = pinch
    keep = (
        "rate_hz",
        "missed_ticks",
        "missed_ticks_outside_machine_stalls",
        "machine_stalls",
        "jitter_ms",
        "latency_ms",
        "latency_ms_outside_machine_stalls",
        "tick_ms",
    )
    result["loop_baseline_bare"] = {k: base[k] for k in keep}
    result["loop_polling_mlp"] = {k: polling[k] for k in ("hands", "event_driven", *keep)}
    for lp in (full, pinch):
        lp["jitter_p99_ratio_vs_bare"] = round(
            lp["jitter_ms"]["p99"] / max(base["jitter_ms"]["p99"], 1e-6), 2
        )
        lp["latency_p50_ratio_vs_polling"] = round(
            lp["latency_ms"]["p50"] / max(polling["latency_ms"]["p50"], 1e-6), 2
        )
    result["vmc"] = _section(bench_vmc, a.vmc_seconds, a.vmc_rate)
    result["drills"] = {
        "garbage_datagrams": _section(drill_garbage),
        "redis_restart": _section(drill_redis),
        "source_silenced_2s": _section(drill_silence),
    }
    result["e2e_fast"] = _section(bench_e2e, a.e2e_seconds)
    lp, d = result["loop"], result["drills"]
    result["load_average_1min_end"] = round(os.getloadavg()[0], 2)
    e2e = [v for v in result["e2e_fast"].values() if isinstance(v, dict) and "fell" in v]
    try:
        result["targets"] = _targets(lp, d, result["vmc"], e2e)
        result["targets_mlp_pinch_loop"] = {
            k: v
            for k, v in _targets(result["loop_mlp_pinch"], d, result["vmc"], e2e).items()
            if k in _LOOP_TARGETS
        }
    except (KeyError, TypeError) as exc:
        result["targets"] = {"error": f"a section failed: {exc}"}
    print(json.dumps(result))


_LOOP_TARGETS = (
    "jitter_p99_le_1ms",
    "no_missed_ticks",
    "no_missed_ticks_outside_machine_stalls",
    "latency_p50_le_1.5ms",
    "latency_p99_le_3ms",
    "latency_p99_le_3ms_outside_machine_stalls",
)


def _targets(lp: dict, d: dict, vmc: dict, e2e: list) -> dict:
    return {
        "jitter_p99_le_1ms": lp["jitter_ms"]["p99"] <= 1.0,
        "no_missed_ticks": lp["missed_ticks"] == 0,
        "no_missed_ticks_outside_machine_stalls": lp["missed_ticks_outside_machine_stalls"] == 0,
        "latency_p50_le_1.5ms": lp["latency_ms"]["p50"] <= 1.5,
        "latency_p99_le_3ms": lp["latency_ms"]["p99"] <= 3.0,
        "latency_p99_le_3ms_outside_machine_stalls": lp.get(
            "latency_ms_outside_machine_stalls", {}
        ).get("p99", float("inf"))
        <= 3.0,
        "vmc_cpu_lt_5pct": vmc["cpu_pct"] < 5.0,
        "garbage_all_counted": d["garbage_datagrams"]["seen"] == d["garbage_datagrams"]["sent"]
        and d["garbage_datagrams"]["receiver_alive"],
        "redis_recovery_le_1s": d["redis_restart"].get("recovery_s", 0) <= 1.0,
        "silence_hold_idle_resume": d["source_silenced_2s"]["hold_after_s"] <= 0.11
        and d["source_silenced_2s"]["idle_after_s"] <= 0.51
        and d["source_silenced_2s"]["max_joint_step_on_resume_rad"]
        <= d["source_silenced_2s"]["velocity_limit_per_tick_rad"] + 1e-9,
        "e2e_no_fall": all(not v["fell"] for v in e2e),
        "e2e_joint_error_le_0.1": bool(e2e)
        and all((v["joint_tracking_error_rad"]["mean"] or 0) <= 0.1 for v in e2e),
    }


if __name__ == "__main__":
    main()
