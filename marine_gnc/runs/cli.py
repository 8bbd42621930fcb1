"""The command-line tools' argument parser: a refused argument is one line, exit code 2.

argparse prints its usage (several lines for a tool with many options) before the error;
a tool of this package prints only the error, which names the argument, the value and what
is allowed (``argument --storage: invalid choice: 'x' (choose from 'mcap', 'sqlite3')``),
and points to ``--help``.
"""

from __future__ import annotations

import argparse


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line on stderr (exit code 2)."""

    def error(self, message: str):
        self.exit(2, f'{self.prog}: error: {" ".join(message.split())} (--help for usage)\n')
