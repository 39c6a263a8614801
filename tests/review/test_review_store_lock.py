"""One writer per review log: a second server (or an import beside a server) on the same store is refused with
a line naming the holder; readers (stats, export) are not; every decision is committed with synchronous=FULL."""

from __future__ import annotations

import subprocess
import sys

import pytest

from drivemrp.errors import DriveMRPError

pytest.importorskip("fastapi")


def test_a_second_writer_is_refused_until_the_first_closes(dataset):
    from drivemrp.review.session import ReviewSession

    first = ReviewSession(dataset, exclusive=True)
    with pytest.raises(DriveMRPError, match=r"in use by another review server or import \(pid \d+\)"):
        ReviewSession(dataset, exclusive=True)
    reader = ReviewSession(dataset)          # stats and export read beside a running server
    reader.close()
    first.close()
    ReviewSession(dataset, exclusive=True).close()


def test_another_process_is_refused_while_one_serves(dataset):
    from drivemrp.review.session import ReviewSession

    holder = ReviewSession(dataset, exclusive=True)
    try:
        result = subprocess.run([sys.executable, "-m", "drivemrp.cli", "review", "import", str(dataset),
                                 "--format", "label-studio", str(dataset / "absent.json")],
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert "in use by another review server or import" in result.stderr
    finally:
        holder.close()


def test_decisions_are_committed_with_synchronous_full(dataset):
    from drivemrp.review.session import ReviewSession

    session = ReviewSession(dataset, exclusive=True)
    try:
        assert session.store._db.execute("PRAGMA synchronous").fetchone()[0] == 2        # FULL
        assert session.store._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    finally:
        session.close()
