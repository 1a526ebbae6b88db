"""``eventtransact describe FILE [FILE ...]``: a summary of each recording."""

from __future__ import annotations

import argparse
import json
import statistics
import sys

from eventtransact.commands.errors import EXIT_USAGE, describe_error


def main(argv: list[str]) -> int:
    """Every file is described; a file that cannot be read is reported (one line) and the status is 2."""
    from eventtransact.events import describe, read_events

    parser = argparse.ArgumentParser(prog="eventtransact describe", description="Summarise event recordings.")
    parser.add_argument("files", nargs="+", help="recordings in any supported format")
    parser.add_argument("--json", action="store_true", help="print one JSON object per file")
    parser.add_argument("--sort", action="store_true", help="sort unsorted timestamps instead of failing")
    args = parser.parse_args(argv)
    status, rates, without_rate = 0, [], 0
    for i, path in enumerate(args.files):
        try:
            summary = describe(read_events(path, sort=args.sort, allow_empty=True))
        except Exception as err:  # noqa: BLE001 - a user error is reported per file; others go to the boundary
            message = describe_error(err)
            if message is None:
                raise
            print(f"eventtransact describe: error: {message}", file=sys.stderr)
            status = EXIT_USAGE
            continue
        if summary.events > 1 and summary.duration_s > 0:
            rates.append(summary.rate_ev_per_s)
        else:
            without_rate += 1
        if args.json:
            print(json.dumps(summary.as_dict()))
        else:
            print(("\n" if i else "") + str(summary))
    if rates and len(rates) + without_rate > 1 and not args.json:  # several files read, one with a rate at least
        print(f"\n{len(rates)} recordings: event rate median {statistics.median(rates) / 1e3:,.1f} k events/s "
              f"(min {min(rates) / 1e3:,.1f}, max {max(rates) / 1e3:,.1f})"
              + (f"; {without_rate} without a rate (fewer than 2 events) left out" if without_rate else ""))
    return status
