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
    from eventtransact.events.describe import describe_filter
    from eventtransact.events.filters import check_filter_us

    parser = argparse.ArgumentParser(prog="eventtransact describe", description="Summarise event recordings.")
    parser.add_argument("files", nargs="+", help="recordings in any supported format")
    parser.add_argument("--json", action="store_true", help="print one JSON object per file")
    parser.add_argument("--sort", action="store_true", help="sort unsorted timestamps instead of failing")
    parser.add_argument("--denoise-us", type=float, default=None, metavar="US",
                        help="also say what the background-activity filter of US microseconds (data.denoise_us) keeps")
    args = parser.parse_args(argv)
    if args.denoise_us is not None:
        try:
            check_filter_us(args.denoise_us, "--denoise-us")
        except ValueError as err:
            parser.error(str(err))
    status, rates, kept_rates, without_rate = 0, [], [], 0
    for i, path in enumerate(args.files):
        try:
            stream = read_events(path, sort=args.sort, allow_empty=True)
            summary = describe(stream)
            kept = describe_filter(stream, args.denoise_us) if args.denoise_us is not None else None
        except Exception as err:  # noqa: BLE001 - a user error is reported per file; others go to the boundary
            message = describe_error(err)
            if message is None:
                raise
            print(f"eventtransact describe: error: {message}", file=sys.stderr)
            status = EXIT_USAGE
            continue
        if summary.events > 1 and summary.duration_s > 0:
            rates.append(summary.rate_ev_per_s)
            if kept is not None:
                kept_rates.append(kept.rate_ev_per_s)
        else:
            without_rate += 1
        if args.json:
            print(json.dumps({**summary.as_dict(), **({"denoised": kept.as_dict()} if kept is not None else {})}))
        else:
            print(("\n" if i else "") + str(summary) + (f"\n{kept}" if kept is not None else ""))
    if rates and len(rates) + without_rate > 1 and not args.json:  # several files read, one with a rate at least
        print(f"\n{len(rates)} recordings: event rate median {statistics.median(rates) / 1e3:,.1f} k events/s "
              f"(min {min(rates) / 1e3:,.1f}, max {max(rates) / 1e3:,.1f})"
              + (f"; after the {args.denoise_us / 1e3:g} ms filter: median {statistics.median(kept_rates) / 1e3:,.1f} "
                 f"(min {min(kept_rates) / 1e3:,.1f}, max {max(kept_rates) / 1e3:,.1f})" if kept_rates else "")
              + (f"; {without_rate} without a rate (fewer than 2 events) left out" if without_rate else ""))
    return status
