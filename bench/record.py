"""Benchmark of demonstration recording; prints ONE JSON line.

1. Recorder: a real redis-server, a publisher of robot state/commands (50 Hz) and a ZMQ camera
   stream of 640x480 JPEGs (30 Hz), and `humdex record` as a child process for --minutes:
   frames recorded vs expected; the recorder's own faults (dropped ticks, duplicated and
   skipped images) apart from the camera's (stall ticks: no new frame by 3/4 period after its
   slot, the last image repeated); tick latency p99 (frame arrival, or stall deadline, to the
   bus sample: the recorder's jitter); the spacing of slots (the timebase), of record times
   and of camera arrivals (the camera's own jitter, which camera-locked ticks inherit);
   recorder CPU (% of one core, from /proc), RSS growth (second half vs first half) and the
   load average at the end.
   The publisher is synthetic (its own process, under SCHED_FIFO where permitted, as a camera's
   hardware clock would be: at normal priority it paused >58 ms a few times in 10 minutes on a
   2-core VM, which shows as camera stalls) unless --sim is given, which runs `humdex sim`
   (the MuJoCo G1 and its rendered 640x480 head camera) as the publisher.
2. Export: --export-episodes x --export-seconds of recorded-format episodes exported to LeRobot
   v3, frames/s; read-back frames/s (sequential episodes and random frames) against a baseline
   measured in the same run: decoding the episodes' own JPEG files.
3. Kill drill: --kills runs of a recorder SIGKILLed at a random time; every complete episode
   must load, every interrupted one must be repaired or marked.
4. With --lerobot-python: exports (one file, and rolled over chunks/files) loaded by LeRobot's
   own `LeRobotDataset` in that interpreter, compared with the project's reader (max absolute
   difference of state, action and pixels; indices). LeRobot cannot be installed beside the
   project (Python >= 3.12, its own torch), which is why this is not a test.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import free_port, start_redis

W, H = 640, 480


def jpeg_pool(n: int = 30) -> list[bytes]:
    """640x480 JPEGs with texture (moving gradients + sensor-like noise), ~50 KB each."""
    from PIL import Image

    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:H, 0:W]
    pool = []
    for i in range(n):
        base = np.stack([(xx + 8 * i) % 256, (yy + 4 * i) % 256, (xx + yy) // 5 % 256], -1)
        img = np.clip(base + rng.normal(0, 4, base.shape), 0, 255).astype(np.uint8)
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="JPEG", quality=85)
        pool.append(buf.getvalue())
    return pool


def publisher(redis_url: str, endpoint: str | None) -> None:
    """Synthetic robot: state/commands on Redis at 50 Hz, camera on ZMQ at 30 Hz; without an
    endpoint only the operator's commands (for `humdex sim`, which publishes state and camera)."""
    import zmq

    from humdex.bus.camera_codec import encode_camera_message
    from humdex.bus.redis_bus import RedisBus
    from humdex.frames import RobotCommand, RobotState

    bus = RedisBus.from_url(redis_url)
    sock = None
    if endpoint:
        sock = zmq.Context.instance().socket(zmq.PUB)
        sock.bind(endpoint)
    pool = jpeg_pool()
    t0 = time.monotonic()
    k_bus = k_cam = 0
    while True:
        now = time.monotonic() - t0
        if now >= k_bus / 50:
            s = np.sin(0.1 * k_bus + np.arange(35))
            hands = {"left": np.full(20, 0.1 * s[0]), "right": np.full(20, -0.1 * s[0])}
            bus.publish_command(RobotCommand(0.0, s * 0.1, hands))
            if sock is not None:
                bus.publish_state(RobotState(0.0, s[:34] * 0.09, hands))
            k_bus += 1
        if sock is None:
            k_cam = 10**12  # no camera: wait for the bus only
        elif now >= k_cam / 30:
            sock.send(encode_camera_message(W, H, pool[k_cam % len(pool)]))
            k_cam += 1
        time.sleep(max(0.0, min(k_bus / 50, k_cam / 30) - (time.monotonic() - t0)))


def proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def proc_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def record_cmd(redis_url, endpoint, out, seconds, episodes) -> list[str]:
    return [
        sys.executable,
        "-m",
        "humdex",
        "record",
        "--robot-data",
        "--redis",
        redis_url,
        "--camera",
        endpoint,
        "--out",
        str(out),
        "--task",
        "bench",
        "--quiet",
        "--episode-seconds",
        str(seconds),
        "--episodes",
        str(episodes),
    ]


def bench_recorder(work: Path, redis_url: str, endpoint: str, minutes: float) -> dict:
    from humdex.record.episode import load_episode

    out = work / "rec"
    seconds = minutes * 60
    child = subprocess.Popen(
        record_cmd(redis_url, endpoint, out, seconds, 1),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:  # the recorder never outlives the bench (a stuck start, an interrupt)
        journal = out / "episode_0000" / "frames.jsonl"
        waited = time.monotonic()
        while not journal.exists() and child.poll() is None:
            if time.monotonic() - waited > 120:
                child.kill()
                raise SystemExit(
                    "the recorder did not start an episode within 120 s "
                    f"(no camera or bus data?): {child.stderr.read().decode()[-300:]}"
                )
            time.sleep(0.01)
        cpu0, t0 = proc_cpu_s(child.pid), time.monotonic()
        rss = []
        cpu1 = t1 = None
        while child.poll() is None:
            try:
                rss.append((time.monotonic() - t0, proc_rss_mb(child.pid)))
                if time.monotonic() - t0 < seconds - 0.5:
                    cpu1, t1 = proc_cpu_s(child.pid), time.monotonic()
            except (FileNotFoundError, ProcessLookupError):
                break
            time.sleep(0.5)
        err = child.stderr.read().decode()
        if child.wait() != 0:
            raise SystemExit(f"recorder failed: {err.strip()[-300:]}")
    finally:
        if child.poll() is None:
            child.kill()
    load_end = os.getloadavg()
    ep = load_episode(out / "episode_0000")
    period = 1000 / 30
    dt = np.diff(ep.stamps("t_record_mono_ms"))
    interval_dev = np.abs(dt - period)
    arrivals = np.array([f["t_img_mono_ms"] for f in ep.frames if not f["camera_stalled"]])
    arrival_dev = np.abs(np.diff(arrivals) - period)
    seqs = np.array([f["camera_seq"] for f in ep.frames])
    stalled = np.array([f["camera_stalled"] for f in ep.frames])
    info = ep.info["recorder"]
    half = [r for t, r in rss if t < seconds / 2]
    second = [r for t, r in rss if t >= seconds / 2]
    shutil.rmtree(out)
    return {
        "record_minutes": minutes,
        "frames": len(ep),
        "frames_expected": round(seconds * 30),
        "dropped_ticks": info["dropped_ticks"],
        "duplicated_images": int(((np.diff(seqs) == 0) & ~stalled[1:]).sum()),
        "skipped_images": int((np.diff(seqs) > 1).sum()),
        "camera_stall_ticks": int(stalled.sum()),
        "camera_fps_measured": info["camera_fps_measured"],
        "tick_latency_p99_ms": info["jitter_p99_ms"],
        "tick_latency_is": info["jitter_is"],
        "record_interval_dev_p99_ms": round(float(np.percentile(interval_dev, 99)), 3),
        "slot_interval_dev_max_ms": round(
            float(np.abs(np.diff(ep.stamps("t_slot_mono_ms")) - period).max()), 3
        ),
        "camera_arrival_interval_dev_p99_ms": round(float(np.percentile(arrival_dev, 99)), 3),
        "camera_arrival_gaps_over_1_75_periods": int((np.diff(arrivals) > 1.75 * period).sum()),
        "record_minus_arrival_p99_ms": round(
            float(np.percentile(ep.stamps("t_record_mono_ms")[~stalled] - arrivals, 99)), 3
        ),
        "recorder_cpu_pct_one_core": round(100 * (cpu1 - cpu0) / (t1 - t0), 1) if t1 else None,
        "rss_mb_first_half_median": round(float(np.median(half)), 1) if half else None,
        "rss_mb_second_half_median": round(float(np.median(second)), 1) if second else None,
        "loadavg_1_5_15_at_end": [round(x, 2) for x in load_end],
    }


def synth_recording(root: Path, episodes: int, seconds: float) -> int:
    """Recorded-format episodes (as the recorder writes them), images from the JPEG pool."""
    from humdex.record.episode import EpisodeWriter, episode_name

    pool = jpeg_pool()
    n = int(seconds * 30)
    rng = np.random.default_rng(1)
    for e in range(episodes):
        w = EpisodeWriter(
            root / episode_name(e),
            {
                "fps": 30,
                "task": "bench",
                "mode": "robot",
                "image": {"width": W, "height": H, "fps": 30},
            },
            fsync_every=10**9,
        )
        for i in range(n):
            v = rng.normal(size=150).round(4).tolist()
            w.add_frame(
                {
                    "state_body": v[:34],
                    "action_body": v[34:69],
                    "state_wuji_hand_left": v[69:89],
                    "state_wuji_hand_right": v[89:109],
                    "action_wuji_qpos_target_left": v[109:129],
                    "action_wuji_qpos_target_right": v[129:149],
                },
                pool[(i + e) % len(pool)],
            )
        w.close()
    return episodes * n


def bench_export(work: Path, episodes: int, seconds: float) -> dict:
    from humdex.bus.camera import decode_jpeg
    from humdex.record.episode import list_episode_dirs, load_episode
    from humdex.record.lerobot import LeRobotDataset, export_lerobot

    rec, ds_dir = work / "exp_rec", work / "exp_ds"
    frames = synth_recording(rec, episodes, seconds)
    # baseline: decoding the recording's own JPEGs (what export and training must beat/meet)
    ep0 = load_episode(list_episode_dirs(rec)[0])
    n_base = min(len(ep0), 300)
    t = time.perf_counter()
    for i in range(n_base):
        decode_jpeg(ep0.image_bytes(i))
    jpeg_fps = n_base / (time.perf_counter() - t)
    t = time.perf_counter()
    export_lerobot(rec, ds_dir, progress=False, log=lambda m: None)
    export_fps = frames / (time.perf_counter() - t)
    ds = LeRobotDataset(ds_dir)
    t = time.perf_counter()
    n_seq = 0
    for e in range(min(ds.num_episodes, 5)):
        n_seq += len(ds.episode(e).frames())
    seq_fps = n_seq / (time.perf_counter() - t)
    rng = random.Random(0)
    idx = [rng.randrange(len(ds)) for _ in range(100)]
    t = time.perf_counter()
    for i in idx:
        ds[i]
    rand_fps = len(idx) / (time.perf_counter() - t)
    t = time.perf_counter()
    clips = 0
    for _ in range(50):  # training-style chunks: 10 consecutive frames at a random start
        e = ds.episode(rng.randrange(ds.num_episodes))
        s = rng.randrange(e.length - 10)
        clips += len(e.frames(s, s + 10))
    clip_fps = clips / (time.perf_counter() - t)
    size_mb = sum(p.stat().st_size for p in ds_dir.rglob("*.mp4")) / 2**20
    shutil.rmtree(rec)
    shutil.rmtree(ds_dir)
    return {
        "export_episodes": episodes,
        "export_seconds": seconds,
        "export_frames": frames,
        "export_fps": round(export_fps, 1),
        "baseline_jpeg_decode_fps": round(jpeg_fps, 1),
        "export_vs_jpeg_decode": round(export_fps / jpeg_fps, 3),
        "read_sequential_fps": round(seq_fps, 1),
        "read_sequential_vs_jpeg_decode": round(seq_fps / jpeg_fps, 3),
        "read_random_frame_fps": round(rand_fps, 1),
        "read_clip10_fps": round(clip_fps, 1),
        "video_mb_per_minute": round(size_mb / (frames / 30 / 60), 2),
    }


def bench_kills(work: Path, redis_url: str, endpoint: str, runs: int) -> dict:
    from humdex.record.episode import episode_state, list_episode_dirs, load_episode
    from humdex.record.repair import repair_recording

    out = work / "kill"
    rng = random.Random(0)
    complete_ok = repaired = marked = failures = 0
    for _ in range(runs):
        child = subprocess.Popen(
            record_cmd(redis_url, endpoint, out, 0.7, 1000),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        while not out.exists() and child.poll() is None:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.3, 2.5))
        child.send_signal(signal.SIGKILL)
        child.wait()
        before = {p.name: episode_state(p) for p in list_episode_dirs(out)}
        for r in repair_recording(out):
            if before[r.episode] == "complete":
                continue
            if r.after == "complete":
                repaired += 1
            else:
                marked += 1
        for p in list_episode_dirs(out):
            if episode_state(p) == "complete":
                try:
                    load_episode(p)
                    complete_ok += before[p.name] == "complete"
                except Exception:  # noqa: BLE001 - count, the JSON line reports it
                    failures += 1
    shutil.rmtree(out, ignore_errors=True)
    return {
        "kill_runs": runs,
        "kill_complete_episodes_loaded": complete_ok,
        "kill_interrupted_repaired": repaired,
        "kill_interrupted_marked": marked,
        "kill_load_failures": failures,
    }


# Runs inside the LeRobot interpreter: loads the export with LeRobot's own dataset class.
_LEROBOT_LOAD = """
import os, sys
os.environ["HF_HUB_OFFLINE"] = "1"
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
root, out, backend = sys.argv[1:4]
ds = LeRobotDataset("local/humdex", root=root, video_backend=backend)
items = [ds[i] for i in range(ds.num_frames)]
np.savez(out, episodes=ds.num_episodes,
         state=np.stack([it["observation.state"].numpy() for it in items]),
         action=np.stack([it["action"].numpy() for it in items]),
         episode=np.array([int(it["episode_index"]) for it in items]),
         frame=np.array([int(it["frame_index"]) for it in items]),
         image=np.stack([(it["observation.images.ego"].numpy().transpose(1, 2, 0) * 255)
                         .round().astype(np.uint8) for it in items]))
"""


def bench_lerobot(work: Path, python: str, backend: str) -> dict:
    """Exports (one file, and rolled over several chunks/files) loaded by LeRobot itself, in
    its own interpreter (it needs Python >= 3.12 and its own torch), against our reader."""
    from humdex.record.lerobot import ExportOptions, LeRobotDataset, export_lerobot

    rec = work / "compat_rec"
    synth_recording(rec, episodes=3, seconds=0.5)
    script = work / "lerobot_load.py"
    script.write_text(_LEROBOT_LOAD)
    out: dict = {"lerobot_backend": backend}
    for name, options in (("one_file", ExportOptions()), ("rolled", ExportOptions(chunks_size=2))):
        if name == "rolled":  # past validation: 0 MB starts a new file per episode
            options.data_files_size_in_mb = options.video_files_size_in_mb = 0
        ds_dir = work / f"compat_{name}"
        export_lerobot(rec, ds_dir, options=options, progress=False, log=lambda m: None)
        if name == "rolled":  # what info.json declares for later writers; LeRobot wants it positive
            info_path = ds_dir / "meta/info.json"
            info = json.loads(info_path.read_text())
            info["data_files_size_in_mb"] = info["video_files_size_in_mb"] = 1
            info_path.write_text(json.dumps(info))
        npz = work / f"compat_{name}.npz"
        res = subprocess.run(
            [python, str(script), str(ds_dir), str(npz), backend],
            capture_output=True,
            text=True,
            timeout=600,
        )
        if res.returncode != 0:
            out[f"lerobot_{name}_loads"] = False
            out[f"lerobot_{name}_error"] = res.stderr.strip().splitlines()[-1:] or ["(no output)"]
            continue
        got, ours = np.load(npz), LeRobotDataset(ds_dir)
        items = [ours[i] for i in range(len(ours))]
        diff = {
            key: float(np.abs(got[arr].astype(float) - np.stack([it[key] for it in items])).max())
            for arr, key in (
                ("state", "observation.state"),
                ("action", "action"),
                ("image", "observation.images.ego"),
            )
        }
        same_index = all(
            (got["episode"][i], got["frame"][i]) == (it["episode_index"], it["frame_index"])
            for i, it in enumerate(items)
        )
        out.update(
            {
                f"lerobot_{name}_loads": True,
                f"lerobot_{name}_episodes": int(got["episodes"]),
                f"lerobot_{name}_same_indices": same_index,
                f"lerobot_{name}_warned_unknown_fields": "Unknown fields in DatasetInfo"
                in res.stderr,
                **{f"lerobot_{name}_max_diff_{k.split('.')[-1]}": v for k, v in diff.items()},
            }
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="recorder run length")
    parser.add_argument("--export-episodes", type=int, default=50)
    parser.add_argument("--export-seconds", type=float, default=30.0)
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--sim", action="store_true", help="publish with `humdex sim`")
    parser.add_argument(
        "--publisher-priority",
        type=int,
        default=20,
        metavar="N",
        help="SCHED_FIFO priority of the synthetic publisher, the stand-in for a "
        "camera's hardware clock (0: normal scheduling; needs root or "
        "CAP_SYS_NICE, reported as publisher_sched_fifo)",
    )
    parser.add_argument(
        "--lerobot-python",
        metavar="PYTHON",
        help="also load exports with LeRobot itself: the interpreter of a separate "
        "environment with `lerobot[dataset]` (Python >= 3.12)",
    )
    parser.add_argument("--lerobot-backend", default="pyav", choices=["pyav", "torchcodec"])
    parser.add_argument("--role", default="bench", help=argparse.SUPPRESS)
    parser.add_argument("--redis", help=argparse.SUPPRESS)
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "publisher":
        publisher(args.redis, args.endpoint)
        return
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # clean up children on kill
    work = Path(tempfile.mkdtemp(prefix="humdex_bench_record_"))
    redis, redis_url = start_redis(work)
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    if args.sim:
        pub_cmd = [
            sys.executable,
            "-m",
            "humdex",
            "sim",
            "--redis",
            redis_url,
            "--camera",
            f"{W}x{H}@30",
            "--camera-endpoint",
            endpoint,
        ]
    else:
        pub_cmd = [
            sys.executable,
            __file__,
            "--role",
            "publisher",
            "--redis",
            redis_url,
            "--endpoint",
            endpoint,
        ]
    pub = subprocess.Popen(pub_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    operator = None
    if args.sim:  # the sim publishes state and camera; the operator's commands come from here
        operator = subprocess.Popen(
            [sys.executable, __file__, "--role", "publisher", "--redis", redis_url],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    result = {"bench": "record", "publisher": "humdex sim" if args.sim else "synthetic"}
    if not args.sim:  # a hardware camera keeps its clock; the stand-in process should too
        from humdex.realtime import set_fifo

        result["publisher_sched_fifo"] = set_fifo(args.publisher_priority, pub.pid)
    try:
        time.sleep(1.5)
        if args.minutes > 0:
            result.update(bench_recorder(work, redis_url, endpoint, args.minutes))
        if args.kills > 0:
            result.update(bench_kills(work, redis_url, endpoint, args.kills))
        if args.export_episodes > 0:
            result.update(bench_export(work, args.export_episodes, args.export_seconds))
        if args.lerobot_python:
            result.update(bench_lerobot(work, args.lerobot_python, args.lerobot_backend))
    finally:
        pub.kill()
        if operator is not None:
            operator.kill()
        redis.kill()
        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
