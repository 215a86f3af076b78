"""`humdex assets list`: where each asset comes from and whether it is ready here."""

from __future__ import annotations

import argparse

COMMAND = ("assets", "list")
HELP = "list the robot models and policies humdex uses and whether each is available"


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--no-verify", action="store_true", help="skip checksum verification (faster)"
    )


def run(args: argparse.Namespace) -> int:
    from humdex.assets.cache import asset_dir
    from humdex.errors import AssetError

    rows = []
    try:
        from humdex.assets.g1 import g1_xml_path

        rows.append(("g1", "ok", str(g1_xml_path())))
    except AssetError as exc:
        rows.append(("g1", "missing", str(exc)))
    from humdex.robots.g1_model import wuji_available

    rows.append(
        (
            "wuji",
            "ok" if wuji_available() else "missing",
            "built from its kinematic table (humdex.assets.wuji)",
        )
    )
    from humdex.assets.twist2 import twist2_policy_path

    try:
        rows.append(("twist2", "ok", str(twist2_policy_path(verify=not args.no_verify))))
    except AssetError as exc:
        rows.append(("twist2", "missing", str(exc)))
    print(f"asset cache: {asset_dir()}")
    for name, status, where in rows:
        print(f"{name:8s} {status:8s} {where}")
    return 0
