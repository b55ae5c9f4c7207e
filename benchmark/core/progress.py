"""Progress bars for long commands: a rate, an ETA, and task-specific stats (e.g. SR).

A thin wrapper over tqdm so that every long command (episode generation, demos,
training, evaluation) reports the same way, and so that CI logs (no TTY) get a few
plain lines instead of thousands of carriage returns.
"""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


class Progress:
    """``Progress(total, "eval")``; ``update(done, sr=0.5)``; ``close()``."""

    def __init__(
        self, total: int, desc: str, *, enabled: bool = True, initial: int = 0, unit="step"
    ):
        self.enabled = enabled
        self._done = initial
        self._bar = (
            tqdm(
                total=total,
                initial=initial,
                desc=desc,
                unit=unit,
                unit_scale=True,
                dynamic_ncols=True,
                mininterval=1.0 if sys.stderr.isatty() else 30.0,
                file=sys.stderr,
            )
            if enabled
            else None
        )

    def update(self, done: int, **stats: Any) -> None:
        """Set the absolute progress to ``done`` and show ``stats`` after the bar."""
        if self._bar is None:
            return
        self._bar.update(done - self._done)
        self._done = done
        if stats:
            self._bar.set_postfix(
                {k: (f"{v:.3f}" if isinstance(v, float) else v) for k, v in stats.items()},
                refresh=False,
            )

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
