"""A progress line on stderr for long commands: rewritten in place on a terminal; in a log, one line per
stage and at most one every LOG_INTERVAL_S seconds."""
from __future__ import annotations

import sys
import time

LOG_INTERVAL_S = 5.0


class ProgressLine:
    """Callable progress(message); `end()` closes the line."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()
        self.last_time, self.last_message = -1e9, ""

    def __call__(self, message: str) -> None:
        now = time.perf_counter() - self.start
        if self.tty:
            self.stream.write(f"\r[{now:6.1f} s] {message[:100]:100s}")
        elif now - self.last_time >= LOG_INTERVAL_S or self._new_stage(message):
            self.stream.write(f"[{now:6.1f} s] {message}\n")
            self.last_time, self.last_message = now, message
        self.stream.flush()

    def _new_stage(self, message: str) -> bool:
        """A message of another stage (its first two ':' fields differ), not a solver step."""
        return message.split(":")[0:2] != self.last_message.split(":")[0:2] and "step" not in message \
            and "SLSQP" not in message

    def end(self) -> None:
        self.stream.write("\n")
        self.stream.flush()
