"""``bag_recover``: make the bag of a recorder that was killed readable (no ROS needed).

    bag_recover runs/trial1 [--keep-original] [--quiet]

Like ``ros2 bag reindex``: every MCAP file of the bag directory is scanned record by record;
a file without its summary and footer (the recorder was killed with SIGKILL, or the power
went) is rewritten from its complete chunks (messages byte for byte, with their times; the
torn or unflushed tail is dropped and its size printed), and ``metadata.yaml`` is rebuilt
from the files: message counts, topics with type and QoS, start and duration. ``bag_player``
and ``analyze`` then open the bag. A finished bag gets the same metadata again.

Prints one line per file and the messages per topic. Exit code 0 when the bag was
recovered, 2 when it cannot be (not a directory, no MCAP file, a sqlite3 bag; the error
names the path).
"""

from __future__ import annotations

import argparse
import sys

from marine_gnc.bags import BagError, recover_bag
from marine_gnc.nodes import cli


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``bag_recover``."""
    ap = cli.ArgumentParser(prog='bag_recover', description=__doc__.split('\n\n')[0],
                            epilog=__doc__.split('\n\n', 2)[2],
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bag', help='bag directory (the MCAP files a recorder left)')
    ap.add_argument('--keep-original', action='store_true',
                    help='keep each rewritten file as <file>.unfinished')
    ap.add_argument('--quiet', action='store_true', help='print nothing on success')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        rec = recover_bag(args.bag, keep_original=args.keep_original)
    except (BagError, OSError) as exc:
        print(f'bag_recover: {exc}', file=sys.stderr)
        return 2
    if not args.quiet:
        for f in rec.files:
            state = 'finished, kept' if f.complete else \
                f'unfinished, rewritten ({f.dropped_bytes} bytes of torn tail dropped)'
            print(f'bag_recover: {rec.path / f.path}: {f.messages} messages, '
                  f'{(f.end - f.start) * 1e-9:.3f} s, {state}')
        counts = ', '.join(f'{t} {n}' for t, n in rec.counts.items())
        print(f'bag_recover: wrote {rec.path / "metadata.yaml"}: {rec.messages} messages '
              f'({counts})')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
