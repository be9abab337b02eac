"""A progress bar on stderr that appears only once a render takes a moment."""

import sys
import time

DELAY_S = 0.5


class Progress:
    def __init__(self, total, label="render", enabled=True, stream=None):
        self.total = max(total, 1)
        self.label = label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.shown = False

    def update(self, done):
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        if elapsed < DELAY_S and done < self.total:
            return
        if elapsed < DELAY_S and not self.shown:
            return
        width = 30
        filled = int(width * done / self.total)
        eta = elapsed / done * (self.total - done) if done else 0.0
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
                          f"{done}/{self.total} passes {elapsed:6.1f}s eta {eta:5.1f}s")
        self.stream.flush()
        self.shown = True

    def close(self):
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
