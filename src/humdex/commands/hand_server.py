"""`humdex hand-server`: on the robot PC, drive one Wuji hand from the Redis bus."""

from __future__ import annotations

import argparse
import sys

COMMAND = ("hand-server",)
HELP = "drive a real Wuji hand (wujihandpy) from the bus: follow/hold/default, low-pass, 500 ms stale cutoff"


def register(parser: argparse.ArgumentParser) -> None:
    from humdex.validate import positive_float

    parser.add_argument("--side", choices=["left", "right"], help="which hand (default right)")
    parser.add_argument(
        "--config", help="YAML file of HandServerConfig settings (flags override it)"
    )
    parser.add_argument(
        "--redis",
        help="Redis URL redis://[:password@]host:port/db (default redis://127.0.0.1:6379/0)",
    )
    parser.add_argument(
        "--serial", help="serial number of the Wuji hand (default: the one connected)"
    )
    parser.add_argument("--rate", dest="rate_hz", type=float, help="control rate, Hz (default 100)")
    parser.add_argument(
        "--cutoff", dest="cutoff_hz", type=float, help="low-pass cutoff on targets, Hz (default 5)"
    )
    parser.add_argument(
        "--driver",
        choices=["wujihandpy", "loopback-test"],
        help="wujihandpy (a real hand, default) or loopback-test (no hardware: a test stand-in)",
    )
    parser.add_argument(
        "--seconds", type=positive_float, help="stop after this long (default: until Ctrl-C)"
    )


def run(args: argparse.Namespace) -> int:
    from humdex.bus.redis_bus import RedisBus
    from humdex.config import load_config
    from humdex.robots.hand_server import (
        HandServer,
        HandServerConfig,
        LoopbackTestDriver,
        WujihandpyDriver,
    )

    cfg = load_config(
        HandServerConfig,
        args.config,
        side=args.side,
        redis=args.redis,
        serial=args.serial,
        rate_hz=args.rate_hz,
        cutoff_hz=args.cutoff_hz,
        driver=args.driver,
    )
    from humdex.errors import ConfigError

    if cfg.side not in ("left", "right"):
        raise ConfigError(f"side must be left or right, got {cfg.side!r}")
    # The device first: without wujihandpy or a hand there is nothing to serve, whatever Redis says.
    driver = (
        WujihandpyDriver(cfg.serial)
        if cfg.driver == "wujihandpy"
        else LoopbackTestDriver(dt=1.0 / cfg.rate_hz)
    )
    bus = RedisBus.from_url(cfg.redis, robot=cfg.robot_key)
    try:
        bus.ping()
    except Exception:
        driver.close()
        raise
    server = HandServer(bus, driver, cfg.side, cfg.rate_hz, cfg.cutoff_hz, cfg.stale_after_s)
    print(
        f"humdex hand-server: {cfg.side} hand via {cfg.driver} on {bus.address} at {cfg.rate_hz:g} Hz; "
        "Ctrl-C stops",
        file=sys.stderr,
    )
    try:
        server.run(args.seconds)
    except KeyboardInterrupt:
        pass
    finally:
        driver.close()
        bus.close()
        print(
            f"humdex hand-server: ticks {dict(server.status)}, malformed values {sum(bus.malformed.values())}",
            file=sys.stderr,
        )
    return 0
