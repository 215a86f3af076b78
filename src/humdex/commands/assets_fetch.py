"""`humdex assets fetch`: download a policy into the asset cache, verified by its sha256."""

from __future__ import annotations

import argparse

COMMAND = ("assets", "fetch")
HELP = (
    "download an asset (twist2: the TWIST2 low-level policy) into the cache and verify its checksum"
)


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=["twist2"], help="asset to fetch")
    parser.add_argument(
        "--url", help="download from this URL instead (a mirror); the checksum is still enforced"
    )
    parser.add_argument(
        "--force", action="store_true", help="download again even if a verified copy is cached"
    )


def run(args: argparse.Namespace) -> int:
    from humdex.assets.twist2 import TWIST2_POLICY_URL, fetch_twist2

    path = fetch_twist2(url=args.url or TWIST2_POLICY_URL, force=args.force)
    print(f"twist2: {path} (sha256 verified)")
    return 0
