"""The review store on its own (no dataset, no server): schema version, the sample index, the append-only
decision log, the writer lock and the SQLite settings each decision relies on. Fast, so that the mutation run
can use it for ``review/store.py``."""

from __future__ import annotations

import dataclasses
import datetime
import fcntl
import math
import sqlite3
import threading

import pytest

from drivemrp.errors import DriveMRPError
from drivemrp.review.sample_index import RULE_VALUE_FIELDS
from drivemrp.review.store import DECISIONS, REVIEW_DB_FILE, ReviewStore, default_db_path, utc_now


def _row(sample_id: str, label: str = "collision", value: float = 1.5) -> dict:
    return {"id": sample_id, "split": "test", "label": label, "source": "procedural", "fingerprint": f"fp-{sample_id}",
            **{name: value for name in RULE_VALUE_FIELDS}}


@pytest.fixture
def store(tmp_path):
    opened = ReviewStore(tmp_path / REVIEW_DB_FILE)
    yield opened
    opened.close()


def test_a_new_store_records_its_schema_version_and_reopens(tmp_path):
    path = tmp_path / REVIEW_DB_FILE
    ReviewStore(path).close()
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() == ("1",)
    again = ReviewStore(path)
    assert again.meta("schema_version") == "1"
    again.close()


@pytest.mark.parametrize("version", ["0", "2", "one"])
def test_another_schema_version_is_refused_naming_it(tmp_path, version):
    path = tmp_path / REVIEW_DB_FILE
    ReviewStore(path).close()
    with sqlite3.connect(path) as db:
        db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (version,))
    with pytest.raises(DriveMRPError, match=rf"review schema version {version}, this DriveMRP reads 1"):
        ReviewStore(path)


def test_a_file_that_is_not_sqlite_is_a_clear_error_and_frees_the_lock(tmp_path):
    path = tmp_path / REVIEW_DB_FILE
    path.write_bytes(b"this is not a database" * 100)
    with pytest.raises(DriveMRPError, match="not a review database"):
        ReviewStore(path, exclusive=True)
    with open(path.with_name(path.name + ".lock"), "a+") as handle:   # nobody holds it any more
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_meta_reads_none_until_set_and_set_replaces(store):
    assert store.meta("dataset_digest") is None
    store.set_meta("note", "a")
    store.set_meta("note", "b")
    assert store.meta("note") == "b"


def test_the_sample_index_round_trips_in_order_with_nan_for_missing_values(store):
    rows = [_row("s2", value=2.25), _row("s1", "no_risk", float("nan")), _row("s3", value=-0.5)]
    store.replace_samples(rows, digest="d1")
    got = store.sample_rows()
    assert [r["id"] for r in got] == ["s2", "s1", "s3"]
    assert got[0]["min_distance_m"] == 2.25 and got[2]["max_departure_m"] == -0.5
    assert all(math.isnan(got[1][name]) for name in RULE_VALUE_FIELDS)
    assert got[1]["label"] == "no_risk" and got[1]["fingerprint"] == "fp-s1"
    assert store.meta("dataset_digest") == "d1"
    with store.lock:   # stored as NULL, not as a NaN REAL
        assert store._db.execute("SELECT min_distance_m FROM samples WHERE id = 's1'").fetchone() == (None,)

    store.replace_samples([_row("s9")], digest="d2")
    assert [r["id"] for r in store.sample_rows()] == ["s9"] and store.meta("dataset_digest") == "d2"


def test_a_failed_index_rebuild_keeps_the_old_index(store):
    store.replace_samples([_row("a"), _row("b")], digest="old")
    broken = [_row("c"), {"id": "d"}]          # the second row lacks its fields
    with pytest.raises(KeyError):
        store.replace_samples(broken, digest="new")
    assert [r["id"] for r in store.sample_rows()] == ["a", "b"]
    assert store.meta("dataset_digest") == "old"


def test_decisions_append_in_order_with_every_field_and_filter_by_sample(store):
    first = store.append(sample_id="s1", fingerprint="f1", reviewer="ann", decision="relabel", label="collision",
                         reason="wrong", note="n", caption="c", previous={"b": 2, "a": [1]}, origin="import",
                         time_utc="2026-01-01T00:00:00.000+00:00")
    second = store.append(sample_id="s2", fingerprint="f2", reviewer="bob", decision="accept")
    third = store.append(sample_id="s1", fingerprint="f1", reviewer="ann", decision="undo", undoes=first.event_id)
    assert first.event_id < second.event_id < third.event_id
    assert [e.event_id for e in store.events()] == [first.event_id, second.event_id, third.event_id]
    assert store.events("s1") == [first, third]
    assert store.events("s2") == [second]
    assert store.events("absent") == []
    stored = store.events("s1")[0]
    assert stored.previous == {"a": [1], "b": 2} and stored.origin == "import" and stored.label == "collision"
    assert (stored.reason, stored.note, stored.caption) == ("wrong", "n", "c")
    assert second.origin == "web" and second.previous is None and store.events("s2")[0].previous is None
    assert stored.as_json()["time_utc"] == "2026-01-01T00:00:00.000+00:00"


@pytest.mark.parametrize("decision", ["approve", "", "ACCEPT"])
def test_an_unknown_decision_is_refused_before_anything_is_written(store, decision):
    with pytest.raises(ValueError, match="expected one of " + ", ".join(DECISIONS)):
        store.append(sample_id="s", fingerprint="f", reviewer="r", decision=decision)
    assert store.events() == []


def test_every_known_decision_is_accepted(store):
    for decision in DECISIONS:
        store.append(sample_id="s", fingerprint="f", reviewer="r", decision=decision)
    assert [e.decision for e in store.events()] == list(DECISIONS)


def test_events_can_be_neither_changed_nor_deleted(store):
    store.append(sample_id="s", fingerprint="f", reviewer="r", decision="accept")
    with store.lock:
        with pytest.raises(sqlite3.DatabaseError, match="append-only"):
            store._db.execute("UPDATE events SET decision = 'reject'")
        with pytest.raises(sqlite3.DatabaseError, match="append-only"):
            store._db.execute("DELETE FROM events")
    assert [e.decision for e in store.events()] == ["accept"]


def test_an_undo_must_name_an_event_that_exists(store):
    with pytest.raises(sqlite3.IntegrityError):
        store.append(sample_id="s", fingerprint="f", reviewer="r", decision="undo", undoes=12345)


def test_each_decision_is_committed_when_acknowledged(store):
    store.append(sample_id="s", fingerprint="f", reviewer="r", decision="accept")
    with sqlite3.connect(store.path) as other:       # another connection sees it without any commit call
        assert other.execute("SELECT decision FROM events").fetchall() == [("accept",)]


def test_the_server_threads_share_one_connection(store):
    errors = []

    def decide():
        try:
            store.append(sample_id="t", fingerprint="f", reviewer="r", decision="skip")
        except Exception as exc:   # noqa: BLE001 (reported below)
            errors.append(exc)

    thread = threading.Thread(target=decide)
    thread.start()
    thread.join()
    assert errors == [] and [e.sample_id for e in store.events()] == ["t"]


def test_the_writer_lock_names_its_holder_and_is_freed_on_close(tmp_path):
    path = tmp_path / REVIEW_DB_FILE
    first = ReviewStore(path, exclusive=True)
    assert path.with_name(path.name + ".lock").read_text() == f"pid {__import__('os').getpid()}"
    with pytest.raises(DriveMRPError, match=r"in use by another review server or import \(pid \d+\)"):
        ReviewStore(path, exclusive=True)
    ReviewStore(path).close()                  # a reader needs no lock
    first.close()
    ReviewStore(path, exclusive=True).close()


def test_times_are_utc_to_the_millisecond():
    stamp = datetime.datetime.fromisoformat(utc_now())
    assert stamp.utcoffset() == datetime.timedelta(0)
    assert len(utc_now().split(".")[1]) == len("123+00:00")


def test_the_store_lives_in_the_dataset_folder(tmp_path):
    assert default_db_path(tmp_path) == tmp_path / "review.sqlite"


def test_events_are_immutable_records(store):
    event = store.append(sample_id="s", fingerprint="f", reviewer="r", decision="accept")
    with pytest.raises(dataclasses.FrozenInstanceError):
        event.decision = "reject"


def test_the_previous_state_is_stored_with_sorted_keys(store):
    """The log's text is canonical: the same state is always the same bytes (diffs and digests of the log)."""
    store.append(sample_id="s", fingerprint="f", reviewer="r", decision="accept", previous={"z": 1, "a": {"c": 2, "b": 3}})
    with store.lock:
        (stored,) = store._db.execute("SELECT previous_json FROM events").fetchone()
    assert stored == '{"a": {"b": 3, "c": 2}, "z": 1}'
