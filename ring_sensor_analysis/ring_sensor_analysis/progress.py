"""A dependency-free text progress bar on stderr (redrawn in place on a terminal)."""

import sys
import time


class Progress:
    def __init__(self, label, total, quiet=False, stream=None, width=30):
        self.label = label
        self.total = max(int(total), 1)
        self.n = 0
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.width = width
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._tty = hasattr(self.stream, 'isatty') and self.stream.isatty()

    def update(self, k=1, note=''):
        self.n = min(self.n + k, self.total)
        now = time.perf_counter()
        if self.quiet or (now - self._last < (0.1 if self._tty else 2.0) and self.n < self.total):
            return
        self._last = now
        frac = self.n / self.total
        fill = int(round(frac * self.width))
        line = (f'{self.label:14s} [{"#" * fill}{"." * (self.width - fill)}] '
                f'{100 * frac:5.1f}% {now - self.t0:6.1f} s {note}')
        if self._tty:
            self.stream.write('\r' + line[:120])
        else:
            self.stream.write(line + '\n')
        self.stream.flush()

    def close(self):
        if self.quiet:
            return
        if self.n < self.total:
            self.n = self.total - 1
            self.update()
        if self._tty:
            self.stream.write('\n')
            self.stream.flush()
