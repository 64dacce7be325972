"""``tvsmc recover BAG [--out DIR]``: rebuild a readable bag after the recorder was killed."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from tvsmc_ros.bag.recover import RecoverError, recover


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    """Command-line options of ``tvsmc recover``."""
    parser = _Parser(
        prog="tvsmc recover",
        description="Rebuild a complete, indexed bag (summary + metadata.yaml) from the MCAP "
        "file of a recorder that was killed. Keeps every complete chunk up to the first "
        "broken record.",
    )
    parser.add_argument("bag", help="bag directory (or its .mcap file)")
    parser.add_argument(
        "--out", default=None, help="new bag directory (default: replace BAG in place)"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``tvsmc recover``; 0 on success, 1 when nothing could be recovered."""
    args = build_parser().parse_args(argv)
    try:
        report = recover(args.bag, args.out)
    except RecoverError as exc:
        print(f"tvsmc recover: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"tvsmc recover: error: {exc.strerror or exc}: {exc.filename or ''}", file=sys.stderr)
        return 1
    counts = ", ".join(f"{t}={n}" for t, n in report.counts.items()) or "no topics"
    state = "file was complete" if report.complete else "file had no summary"
    print(
        f"recovered {report.message_count} messages from {report.chunks} chunks "
        f"({state}) into {report.output}: {counts}"
    )
    if report.reason:
        print(
            f"tvsmc recover: warning: stopped at byte {report.stopped_at}: {report.reason}",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
