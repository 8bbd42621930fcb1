"""``bag_recover``: a readable copy of a damaged or unfinished bag; the input is never written.

    bag_recover runs/trial1 [-o runs/trial1_recovered] [--quiet]

Like ``mcap recover`` (and ``ros2 bag reindex`` for a killed recorder's bag): every MCAP
file of the bag directory is read record by record and a new bag is written (default
``<bag>_recovered`` beside the input; an existing output is refused). A file intact from
magic to footer is copied byte for byte; any other (the recorder was killed with SIGKILL or
the power went, a torn tail, flipped bits, a zeroed magic) is rewritten from its whole,
CRC-checked chunks: a bad chunk is skipped and every good chunk after it kept, messages byte
for byte with their times. ``metadata.yaml`` of the new bag is built from the files. On a
failed write (a full disk) the new bag is removed again: no partial or empty file is left.

Prints one line per file and per problem found, and the messages per topic. Exit code 0
when nothing was lost (a killed recorder's bag whose last chunk was whole, a finished bag),
1 when the bag was recovered but data was dropped (bad chunks, a torn tail, a bad magic:
what and how much is printed), 2 when it cannot be recovered (not a directory, no MCAP
file, a sqlite3 bag, an existing output, a failed write; the error names the path).
"""

from __future__ import annotations

import argparse
import sys

from marine_gnc.bags import BagError, recover_bag
from marine_gnc.runs import cli


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``bag_recover``."""
    ap = cli.ArgumentParser(prog='bag_recover', description=__doc__.split('\n\n')[0],
                            epilog=__doc__.split('\n\n', 2)[2],
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bag', help='bag directory (the MCAP files a recorder left); only read')
    ap.add_argument('-o', '--output', default=None,
                    help='the new bag directory (default <bag>_recovered; must not exist)')
    ap.add_argument('--quiet', action='store_true', help='print nothing when nothing was lost')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        rec = recover_bag(args.bag, output=args.output)
    except (BagError, OSError) as exc:
        print(f'bag_recover: {exc}', file=sys.stderr)
        return 2
    if not args.quiet or rec.lost:
        for f in rec.files:
            if f.complete:
                state = 'intact, copied'
            elif not f.lost:
                state = 'unfinished, rewritten (nothing dropped)'
            else:
                state = (f'damaged, rewritten: {f.bad_chunks} bad chunks skipped, '
                         f'{f.lost_messages} messages known lost, {f.dropped_bytes} bytes '
                         f'dropped' + (', no MCAP magic' if f.bad_magic else ''))
            print(f'bag_recover: {rec.source / f.path}: {f.messages} messages kept, '
                  f'{(f.end - f.start) * 1e-9:.3f} s, {state}')
            if f.lost:
                for p in f.problems:
                    print(f'bag_recover:   {p}')
        counts = ', '.join(f'{t} {n}' for t, n in rec.counts.items())
        print(f'bag_recover: wrote {rec.path}: {rec.messages} messages ({counts}); '
              f'{rec.source} left as it was')
    if rec.lost:
        print(f'bag_recover: {rec.source}: data was lost (see above); the recovered bag '
              f'{rec.path} holds what was intact', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
