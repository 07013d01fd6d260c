"""``report.json``: what a report folder was built for and which notebooks finished (``--resume``)."""

from __future__ import annotations

from typing import Literal

from twomass.core.schema.base import Strict, text

__all__ = ["ReportRecord"]


class ReportRecord(Strict):
    """A report's options and progress, written by ``twomass report`` as it goes."""

    format: Literal["twomass-report/1"]
    params: text(max_length=4096) | None
    port: text(max_length=4096) | None
    quick: bool
    notebooks: text(max_length=4096)
    done: list[text(max_length=8)]
    complete: bool
