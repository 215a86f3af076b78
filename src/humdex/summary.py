"""How a session command ends: a few lines a person reads on a terminal, the JSON for programs.

When stdout is a terminal, `teleop`, `replay`, `demo`, `deploy` and `sim` print a short human
summary; the full JSON goes to their `--stats`/`--report` file, or to stdout with `--json`.
When stdout is a pipe or a file (scripts, tests), they print the JSON as one line, as always.
"""

from __future__ import annotations

import json
import sys


def emit(summary: dict, lines: list[str], force_json: bool = False, stream=None) -> None:
    """Print `lines` on a terminal, else (or with `force_json`) the JSON line."""
    stream = stream or sys.stdout
    if force_json or not stream.isatty():
        print(json.dumps(summary), file=stream)
    else:
        print("\n".join(lines), file=stream)


def _fell(s: dict) -> str | None:
    if "fell" not in s:
        return None
    if s["fell"] is None:
        return "fall unknown: no fresh robot state on the bus"
    if s["fell"]:
        return f"robot FELL at {s.get('fell_at_s')} s"
    tracking = (s.get("joint_tracking_error_rad") or {}).get("mean")
    extra = f", joint tracking error {tracking:.3f} rad mean" if tracking is not None else ""
    return f"robot stayed up{extra}"


def session_lines(s: dict) -> list[str]:
    """teleop / replay / demo: robot, outcome, loop timing, clamps, faults."""
    loop = s.get("loop", {})
    lines = [f"robot: {s.get('robot')} ({s.get('robot_mode')}), hands: {s.get('hands')}"]
    if (fell := _fell(s)) is not None:
        lines.append(fell)
    latency = s.get("latency_ms", {})
    lines.append(
        f"loop {s.get('loop_rate_hz')} Hz, latency p99 {latency.get('p99')} ms, "
        f"missed ticks {s.get('missed_ticks')}"
    )
    if loop.get("clamped_ticks"):
        by = ", ".join(f"{k} {v}" for k, v in loop.get("clamped_by", {}).items())
        lines.append(f"clamped {loop['clamped_ticks']} of {loop.get('published')} commands ({by})")
    faults = s.get("faults") or {}
    lines.append("faults: " + (", ".join(f"{k} {v}" for k, v in faults.items()) or "none"))
    return lines


def deploy_lines(r: dict) -> list[str]:
    lines = [f"policy {r.get('policy')} on {r.get('robot')} ({r.get('execution')})"]
    if (fell := _fell(r)) is not None:
        lines.append(fell)
    lines.append(
        f"{r.get('ticks')} ticks, {r.get('published')} published, inference p50 "
        f"{r.get('inference_ms_p50')} / p99 {r.get('inference_ms_p99')} ms, period "
        f"jitter p99 {r.get('period_jitter_ms_p99')} ms"
    )
    lines.append(
        f"held {r.get('held_ticks')}, stale state {r.get('stale_state_ticks')}, "
        f"clamped {r.get('clamped_ticks')}, missed deadlines {r.get('missed_deadlines')}"
    )
    if video := r.get("video"):
        lines.append(
            f"rollout video {video['path']}: {video['frames']} frames"
            + (f" ({video['error']})" if video.get("error") else "")
        )
    return lines


def sim_lines(s: dict) -> list[str]:
    lines = [
        ", ".join(
            f"{k} {v}"
            for k, v in s.items()
            if isinstance(v, (int, float, str)) and not isinstance(v, bool)
        )
    ]
    if (fell := _fell(s)) is not None:
        lines.append(fell)
    return lines
