"""Progress on stderr, for the CLI and the demo alike: a bar on a terminal, plain lines in
a file or a CI log.

A tqdm bar redraws itself with carriage returns, which a file keeps as one line of dozens
of frames; there a line every LOG_INTERVAL_S (and one at the end) says the same. The bar
leaves out tqdm's own rate: the bars that have a rate show the project's, which counts
what matters (robots simulated, samples trained) rather than callbacks.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable
from typing import TYPE_CHECKING

from tqdm import tqdm

if TYPE_CHECKING:
    from morphid.services.client import Client

LOG_INTERVAL_S = 5.0  # at most one plain progress line this often when stderr is not a terminal
BAR_FORMAT = "{l_bar}{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}<{remaining}{postfix}]"
LINE_FORMAT = "{desc}: {n_fmt}/{total_fmt} {unit} ({percentage:.0f}%), {elapsed} elapsed{postfix}"
LINE_FORMAT_NO_TOTAL = "{desc}: {n_fmt} {unit}, {elapsed} elapsed{postfix}"


def progress_bar(
    total: int | None, unit: str, desc: str, iterable: Iterable | None = None, disable: bool = False
) -> tqdm:
    """A bar of `total` `unit`s on a terminal, plain lines elsewhere."""
    kind = tqdm if sys.stderr.isatty() else LogLines
    return kind(iterable, total=total, unit=unit, desc=desc, file=sys.stderr, disable=disable, bar_format=BAR_FORMAT)


class LogLines(tqdm):
    """tqdm for a file or a CI log: a plain line at most every LOG_INTERVAL_S, and the last
    count when it closes."""

    def __init__(self, *args, **kwargs) -> None:
        self._last_line, self._last_text = -math.inf, ""
        super().__init__(*args, mininterval=LOG_INTERVAL_S, leave=False, **kwargs)

    def refresh(self, nolock: bool = False, lock_args: tuple | None = None) -> bool:
        """tqdm refreshes on every new postfix or description; a log gets one line a period.
        A disabled bar (tqdm sets up no clock for it) writes nothing."""
        if not self.disable and self._time() - self._last_line >= LOG_INTERVAL_S:
            self._line()
        return True

    def display(self, msg: str | None = None, pos: int | None = None) -> bool:
        """Nothing to draw or clear in place: lines are written by `_line` alone."""
        return False

    def close(self) -> None:
        if not self.disable:
            self._line()
        super().close()

    def _line(self) -> None:
        self._last_line = self._time()
        layout = LINE_FORMAT if self.total else LINE_FORMAT_NO_TOTAL
        text = self.format_meter(**{**self.format_dict, "bar_format": layout, "prefix": self.desc.removesuffix(": ")})
        if text != self._last_text:  # the closing count, unless the last line said it already
            self.fp.write(text + "\n")
            self.fp.flush()
            self._last_text = text


def wait_with_bar(client: Client, job: dict) -> dict:
    """Poll a job to its end with a progress bar of robots done."""
    with progress_bar(job["progress"]["robots_total"] or None, "robots", job["kind"]) as bar:

        def update(view: dict) -> None:
            progress = view["progress"]
            bar.total = progress["robots_total"] or bar.total
            bar.update(progress["robots_done"] - bar.n)
            bar.set_postfix(state=view["state"], shards=f"{progress['shards_done']}/{progress['shards_total']}")

        return client.wait(job["id"], update)
