"""TWIST2 interop: TWIST2's own low-level server driven by `humdex teleop`, and the official HumDex
converter reading a fresh `humdex record` recording, both run unchanged from local checkouts.

    python bench/twist2_interop.py --twist2 TWIST2_CHECKOUT [--humdex HUMDEX_CHECKOUT]
                                   [--deploy CHECKPOINT] [--bvh CLIP.bvh] [--seconds 20]
                                   [--policy-hz 50] [--python PY]

Robot half: a private redis-server on 127.0.0.1:6379 (the port TWIST2 hard-codes; a taken port is
reported, never shared), `humdex teleop` streaming the clip, then TWIST2's unchanged
`deploy_real/server_low_level_g1_sim.py` (as its sim2sim.sh runs it, on the CPU) under a virtual
display (Xvfb) for its passive viewer when there is no DISPLAY. Reported: whether the server was
alive at the end, its policy rate (its own printed lines, and its GETs counted by Redis: four per
policy tick), and roll/pitch read back from state_body_* (fell: |roll| or |pitch| > 1 rad).
With --deploy CHECKPOINT the same server is then handed over to `humdex deploy` (Wuji hand states
from `humdex hand-server --driver loopback-test`, the stand-in for the hands) and watched again.

Data half (--humdex): `humdex sim` (kinematic, small camera) fed by `humdex teleop`, recorded by
`humdex record`, then the checkout's `act/convert_to_hdf5.py --verify` on those episodes.

Prints one JSON line. A missing checkout file or dependency is one line `twist2_interop: missing:
...` on stderr (and `"missing"` in the JSON), exit status 2. TWIST2's code is run, never copied.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import free_port

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
TWIST2_PORT = 6379  # hard-coded in TWIST2's servers (redis.Redis(host='localhost', port=6379))
SERVER = Path("deploy_real") / "server_low_level_g1_sim.py"
XML = Path("assets") / "g1" / "g1_sim2sim_29dof.xml"
POLICY = Path("assets") / "ckpts" / "twist2_1017_20k.onnx"
CONVERTER = Path("act") / "convert_to_hdf5.py"
TWIST2_MODULES = (
    "redis",
    "mujoco",
    "mujoco.viewer",
    "torch",
    "rich",
    "tqdm",
    "onnxruntime",
    "numpy",
)
HUMDEX_MODULES = ("h5py", "numpy", "PIL", "tqdm")
FALL_TILT_RAD = 1.0


class Missing(Exception):
    """A checkout file, a program or a Python module the check needs is not there."""


def missing_modules(python: str, modules: tuple[str, ...]) -> list[str]:
    code = (
        "import importlib, sys\nbad = []\nfor m in sys.argv[1:]:\n    try: importlib.import_module(m)\n"
        "    except Exception: bad.append(m)\nprint(' '.join(bad))"
    )
    out = subprocess.run(
        [python, "-c", code, *modules], capture_output=True, text=True, timeout=120, check=False
    )
    return out.stdout.split() if out.returncode == 0 else list(modules)


def check_inputs(args) -> None:
    need = {
        "a checkout of amazon-far/TWIST2 (--twist2)": [
            args.twist2 / f for f in (SERVER, XML, POLICY)
        ],
        "the clip (--bvh)": [args.bvh],
    }
    if args.humdex is not None:
        need["a checkout of the official HumDex repository (--humdex)"] = [args.humdex / CONVERTER]
    for what, files in need.items():
        absent = [str(f) for f in files if not f.is_file()]
        if absent:
            raise Missing(f"{', '.join(absent)}: not {what}")
    if args.deploy is not None and not args.deploy.is_dir():
        raise Missing(f"{args.deploy}: not a checkpoint folder (--deploy)")
    if not shutil.which("redis-server"):
        raise Missing("redis-server (apt-get install redis-server)")
    if not os.environ.get("DISPLAY") and not shutil.which("Xvfb"):
        raise Missing(
            "a display for TWIST2's passive viewer: set DISPLAY or install Xvfb (apt-get install xvfb)"
        )
    bad = missing_modules(args.python, TWIST2_MODULES + (HUMDEX_MODULES if args.humdex else ()))
    if bad:
        raise Missing(
            f"Python modules {', '.join(bad)} in {args.python} (pip install {' '.join(bad)})"
        )


def port_taken(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


class Processes:
    """The processes this check starts, each logging to a file; all stopped on exit."""

    def __init__(self, workdir: Path):
        self.workdir = workdir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str], **kw) -> subprocess.Popen:
        with open(self.workdir / f"{name}.log", "w") as log:
            self.procs[name] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, **kw)
        return self.procs[name]

    def log(self, name: str) -> str:
        return (self.workdir / f"{name}.log").read_text(errors="replace")

    def stop(self, name: str, sig: int = signal.SIGTERM) -> int | None:
        proc = self.procs.pop(name, None)
        if proc is None:
            return None
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        return proc.returncode

    def stop_all(self) -> None:
        for name in reversed(list(self.procs)):
            self.stop(name)


def wait_for(predicate, timeout_s: float, what: str, procs: Processes, watch: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        proc = procs.procs.get(watch)
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"{watch} exited before {what}: {procs.log(watch)[-800:]}")
        time.sleep(0.1)
    raise RuntimeError(f"timed out after {timeout_s:.0f} s waiting for {what}")


def start_redis(procs: Processes) -> None:
    procs.start(
        "redis",
        [
            "redis-server",
            "--port",
            str(TWIST2_PORT),
            "--bind",
            "127.0.0.1",
            "--save",
            "",
            "--appendonly",
            "no",
            "--dir",
            str(procs.workdir),
        ],
    )
    wait_for(lambda: port_taken(TWIST2_PORT), 10, "redis-server", procs, "redis")


def start_display(procs: Processes, env: dict) -> None:
    """A small virtual screen (the viewer's window, rendered in software, stays cheap); Xvfb picks
    a free display number and writes it once it accepts clients."""
    if os.environ.get("DISPLAY"):
        return
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", "1", "-screen", "0", "480x360x24", "-nolisten", "tcp"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    procs.procs["xvfb"] = proc
    number = proc.stdout.readline().strip()
    if not number.isdigit():
        raise RuntimeError("Xvfb did not start")
    env["DISPLAY"] = f":{number}"


def teleop_argv(bvh: Path, seconds: float, hands: str = "none") -> list[str]:
    return [
        sys.executable,
        "-m",
        "humdex",
        "teleop",
        "--body",
        f"bvh:{bvh}?loop=1",
        "--hands",
        hands,
        "--robot",
        f"redis://127.0.0.1:{TWIST2_PORT}/0",
        "--seconds",
        f"{seconds:g}",
    ]


def robot_half(args, procs: Processes, client, env: dict) -> dict:
    """TWIST2's server started on humdex teleop's stream, then (with --deploy) handed over to
    `humdex deploy` with loopback hand servers publishing the Wuji hand states it observes."""
    from humdex.bus import keys

    start_display(procs, env)
    # humdex first: TWIST2's server reads the command keys on its first tick
    procs.start("teleop", teleop_argv(args.bvh, args.seconds + 120), env=env)
    read_set = list(keys.twist2_read_set())
    wait_for(
        lambda: all(v is not None for v in client.mget(read_set)),
        90,
        "humdex teleop to publish TWIST2's read set",
        procs,
        "teleop",
    )
    twist2_env = dict(
        env, PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", LP_NUM_THREADS="1"
    )
    procs.start(
        "twist2",
        [
            args.python,
            SERVER.name,
            "--xml",
            str(Path("..") / XML),
            "--policy",
            str((args.twist2 / POLICY).resolve()),
            "--device",
            "cpu",
            "--measure_fps",
            "1",
            "--policy_frequency",
            str(args.policy_hz),
            "--limit_fps",
            "1",
        ],
        cwd=args.twist2 / "deploy_real",
        env=twist2_env,
    )
    wait_for(
        lambda: _state(client, keys.state_body()) is not None,
        120,
        "TWIST2's first state",
        procs,
        "twist2",
    )
    result = {
        "server": str(SERVER),
        "policy_hz_asked": args.policy_hz,
        "teleop": watch_server(args, procs, client, "teleop"),
    }
    procs.stop("teleop", signal.SIGINT)
    if args.deploy is not None and result["teleop"]["alive"]:
        url = f"redis://127.0.0.1:{TWIST2_PORT}/0"
        for side in keys.SIDES:
            procs.start(
                f"hand_{side}",
                [
                    sys.executable,
                    "-m",
                    "humdex",
                    "hand-server",
                    "--side",
                    side,
                    "--driver",
                    "loopback-test",
                    "--redis",
                    url,
                ],
                env=env,
            )
        before = client.get(keys.T_ACTION)
        procs.start(
            "deploy",
            [
                sys.executable,
                "-m",
                "humdex",
                "deploy",
                "--policy",
                str(args.deploy),
                "--robot",
                url,
                "--seconds",
                f"{args.seconds + 120:g}",
                "--threads",
                "1",
            ],
            env=env,
        )
        wait_for(
            lambda: client.get(keys.T_ACTION) != before,
            120,
            "humdex deploy to publish",
            procs,
            "deploy",
        )
        result["deploy"] = watch_server(args, procs, client, "deploy")
        procs.stop("deploy", signal.SIGINT)
    result["server_log_tail"] = (
        procs.log("twist2")[-300:] if not result["teleop"]["alive"] else None
    )
    procs.stop("twist2", signal.SIGINT)
    procs.stop("xvfb")
    return result


def watch_server(args, procs: Processes, client, publisher: str) -> dict:
    """`args.seconds` of TWIST2's server on one humdex stream: alive, rate, tilt, command age."""
    from humdex.bus import keys

    log_start = len(procs.log("twist2"))
    gets0, t0 = _get_calls(client), time.monotonic()
    roll = pitch = action_age_max = 0.0
    fell_at = last_stamp = None
    while time.monotonic() - t0 < args.seconds and procs.procs["twist2"].poll() is None:
        state = _state(client, keys.state_body())
        stamp, t_action = client.mget([keys.T_STATE, keys.T_ACTION])
        action_age_max = max(action_age_max, time.time() - int(t_action) / 1000)
        if state is not None:
            roll, pitch = max(roll, abs(state[3])), max(pitch, abs(state[4]))
            if fell_at is None and max(abs(state[3]), abs(state[4])) > FALL_TILT_RAD:
                fell_at = round(time.monotonic() - t0, 2)
        last_stamp = stamp or last_stamp
        time.sleep(0.1)
    elapsed = time.monotonic() - t0
    rate = (_get_calls(client) - gets0) / 4 / elapsed
    state_age_s = None if last_stamp is None else round(time.time() - int(last_stamp) / 1000, 3)
    alive = procs.procs["twist2"].poll() is None
    log = procs.log("twist2")[log_start:]
    printed = [
        float(x) for x in re.findall(r"Policy Execution FPS \(last 100 steps\): ([0-9.]+) Hz", log)
    ]
    crash = next(
        (line for line in log.splitlines() if "Error" in line or "Traceback" in line), None
    )
    return {
        "seconds": round(elapsed, 1),
        "alive": alive and crash is None and state_age_s is not None and state_age_s < 1.0,
        "crash": crash,
        "policy_hz_by_redis_gets": round(rate, 1),
        # its sim steps 1 kHz of robot time per wall second at best; below that the policy
        # still runs at policy_hz of robot time, the machine is just slower than real time
        "server_real_time_factor": round(rate / args.policy_hz, 2),
        "policy_hz_printed_median": sorted(printed)[len(printed) // 2] if printed else None,
        "state_age_at_end_s": state_age_s,
        f"humdex_{publisher}_alive": procs.procs[publisher].poll() is None,
        "t_action_max_age_s": round(action_age_max, 3),
        "max_abs_roll_rad": round(roll, 3),
        "max_abs_pitch_rad": round(pitch, 3),
        "fell": fell_at is not None,
        "fell_at_s": fell_at,
    }


def _state(client, key: str) -> list | None:
    raw = client.get(key)
    value = None if raw is None else json.loads(raw)
    return (
        value if isinstance(value, list) and len(value) == 34 else None
    )  # its first write is 127 zeros


def _get_calls(client) -> int:
    return int(client.info("commandstats").get("cmdstat_get", {}).get("calls", 0))


def data_half(args, procs: Processes, client, env: dict) -> dict:
    client.flushdb()
    url = f"redis://127.0.0.1:{TWIST2_PORT}/0"
    endpoint = f"tcp://127.0.0.1:{free_port()}"
    out = procs.workdir / "recording"
    procs.start(
        "sim",
        [
            sys.executable,
            "-m",
            "humdex",
            "sim",
            "--redis",
            url,
            "--no-policy",
            "--camera",
            "160x120@30",
            "--camera-endpoint",
            endpoint,
        ],
        env=env,
    )
    procs.start("teleop", teleop_argv(args.bvh, 120, hands="synthetic"), env=env)
    from humdex.bus import keys

    wait_for(
        lambda: (
            client.get(keys.state_body()) is not None and client.get(keys.action_body()) is not None
        ),
        90,
        "humdex sim and teleop on the bus",
        procs,
        "sim",
    )
    record = subprocess.run(
        [
            sys.executable,
            "-m",
            "humdex",
            "record",
            "--robot-data",
            "--redis",
            url,
            "--camera",
            endpoint,
            "--out",
            str(out),
            "--task",
            "twist2 interop",
            "--episode-seconds",
            "2",
            "--episodes",
            str(args.episodes),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=180,
        env=env,
        check=False,
    )
    procs.stop("teleop", signal.SIGINT)
    procs.stop("sim", signal.SIGINT)
    episodes = sorted(p.name for p in out.glob("episode_*")) if out.is_dir() else []
    result = {"record_exit": record.returncode, "episodes": episodes}
    if record.returncode != 0 or not episodes:
        result["record_error"] = (record.stderr or record.stdout)[-600:]
        return result
    convert = subprocess.run(
        [
            args.python,
            CONVERTER.name,
            "--dataset_dir",
            str(out),
            "--output",
            str(procs.workdir / "dataset.hdf5"),
            "--verify",
        ],
        cwd=args.humdex / "act",
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(env, OMP_NUM_THREADS="1"),
        check=False,
    )
    text = convert.stdout + convert.stderr
    result.update(
        {
            "converter": str(CONVERTER),
            "converter_exit": convert.returncode,
            "verified": convert.returncode == 0 and "All verification checks passed" in text,
        }
    )
    if not result["verified"]:
        result["converter_error"] = text.strip().splitlines()[-1] if text.strip() else ""
    return result


def passed(result: dict, args) -> bool:
    """Every stream kept the server alive and upright, its publisher alive; the data verified."""
    robot = result.get("robot", {})
    streams = [robot.get("teleop")] + ([robot.get("deploy")] if args.deploy else [])
    good = all(
        w
        and w["alive"]
        and not w["fell"]
        and all(v for k, v in w.items() if k.startswith("humdex_"))
        for w in streams
    )
    return good and (args.humdex is None or bool(result.get("data", {}).get("verified")))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--twist2", type=Path, required=True, help="a local checkout of amazon-far/TWIST2"
    )
    p.add_argument("--humdex", type=Path, help="a local checkout of the official HumDex repository")
    p.add_argument(
        "--bvh",
        type=Path,
        default=SHARED / "data" / "mocap" / "cmu_01_01.bvh",
        help="the clip humdex teleop streams (looped)",
    )
    p.add_argument("--seconds", type=float, default=20.0, help="how long TWIST2's server runs")
    p.add_argument("--policy-hz", type=int, default=50, help="TWIST2's --policy_frequency")
    p.add_argument(
        "--deploy",
        type=Path,
        help="an ACT checkpoint folder: also drive TWIST2's server "
        "with humdex deploy (Wuji hand states from loopback hand servers)",
    )
    p.add_argument("--episodes", type=int, default=2, help="episodes recorded for the data half")
    p.add_argument(
        "--python",
        default=sys.executable,
        help="the interpreter that runs TWIST2's and HumDex's programs (their dependencies)",
    )
    args = p.parse_args()
    result: dict = {"bench": "twist2_interop"}
    try:
        check_inputs(args)
        if port_taken(TWIST2_PORT):
            raise Missing(
                f"a free 127.0.0.1:{TWIST2_PORT} (TWIST2 hard-codes it; something listens there)"
            )
    except Missing as exc:
        print(f"twist2_interop: missing: {exc}", file=sys.stderr)
        print(json.dumps({**result, "missing": str(exc)}))
        return 2
    import redis

    workdir = Path(tempfile.mkdtemp(prefix="twist2_interop_"))
    procs = Processes(workdir)
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT / "src"), os.environ.get("PYTHONPATH")])),
    )
    try:
        start_redis(procs)
        client = redis.Redis(port=TWIST2_PORT)
        result["robot"] = robot_half(args, procs, client, env)
        if args.humdex is not None:
            result["data"] = data_half(args, procs, client, env)
    except RuntimeError as exc:
        result["error"] = str(exc)
    finally:
        procs.stop_all()
        shutil.rmtree(workdir, ignore_errors=True)
    print(json.dumps(result))
    ok = passed(result, args)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
