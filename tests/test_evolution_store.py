"""Tests of the SQLite run store: round trips, WAL readers during writes, and clear errors for foreign or corrupt
files."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from hexsitl.cli.main import main
from hexsitl.errors import RunStoreError
from hexsitl.evolution.config import PRESETS
from hexsitl.evolution.population import Body
from hexsitl.evolution.records import GenerationRecord
from hexsitl.evolution.store import APPLICATION_ID, SCHEMA_VERSION, RunStore
from hexsitl.evolution.task import Finished, IndividualOutcome, IndividualTask
from hexsitl.models.genome import standard_genome


def _task(key="ind/00000", individual=0, seed=11):
    genome = tuple(map(tuple, standard_genome()))
    return IndividualTask(key, "individual" if individual is not None else "baseline", individual,
                          genome, "5in", "x", seed, 100, "realistic", 1, "", "/nowhere")


def _finished(rewards, steps):
    outcome = IndividualOutcome(7.0, 7, 3.25, 12.5, False, 1000, 1.5, 0.25, rewards, steps,
                                "model.zip", "normalisation.npz", {"note": "x"})
    return Finished(outcome, {"t_b": 1}, "host", 123, 2.0)


def _store(tmp_path):
    store = RunStore.create(tmp_path / "run", PRESETS["quick"])
    body = Body(standard_genome(), None, 1, None, (), True, {"feasible": True, "u": [0.5] * 6})
    store.add_bodies(0, [(0, 0, body, 0.25)])
    return store


def test_round_trip(tmp_path):
    store = _store(tmp_path)
    rewards = np.random.default_rng(0).normal(size=500)
    steps = np.cumsum(np.arange(1, 501))
    store.add_training(_task(), _finished(rewards, steps), "ind/00000")
    store.add_training(_task("baseline/0", None), None)
    store.add_generation(GenerationRecord(0, (0,), (7.0,), 7.0, 7.0, 0.0, 0.25, "t"))
    store.close()
    with RunStore.open(tmp_path / "run", check=True) as s:
        assert s.config == PRESETS["quick"]
        [ind] = s.individuals()
        assert np.array_equal(ind.genome, standard_genome()) and ind.hover["u"] == [0.5] * 6
        assert ind.feasible and ind.novelty == 0.25 and ind.parent is None
        t = {r.key: r for r in s.trainings()}
        assert t["ind/00000"].fitness == 7.0 and t["ind/00000"].lap_time == 3.25
        assert t["ind/00000"].model_path == "ind/00000/model.zip" and t["ind/00000"].dynamics == {"t_b": 1}
        assert not t["baseline/0"].trained and t["baseline/0"].fitness == 0.0
        assert t["baseline/0"].replicate == 0 and t["ind/00000"].replicate is None
        r, st = s.curve("ind/00000")
        assert np.array_equal(r, rewards) and np.array_equal(st, steps)  # bit-exact
        assert s.generations()[0].population == (0,)
        conn = sqlite3.connect(s.path)
        assert conn.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        conn.close()


def test_every_insert_names_the_columns_of_its_table(tmp_path):
    from hexsitl.evolution.store import _COLUMNS

    _store(tmp_path).close()
    conn = sqlite3.connect(tmp_path / "run" / "run.sqlite")
    for table, columns in _COLUMNS.items():
        in_schema = tuple(row[1] for row in conn.execute(f"PRAGMA table_info({table})"))
        assert columns == in_schema, table
    conn.close()


def test_a_reader_sees_committed_data_while_the_writer_holds_a_transaction(tmp_path):
    store = _store(tmp_path)
    with store._transaction() as c:  # the writer is in the middle of a transaction
        c.execute("INSERT INTO meta VALUES ('pending', '1')")
        with RunStore.open(tmp_path / "run", readonly=True) as reader:
            assert len(reader.individuals()) == 1 and reader.meta("pending") is None
    with RunStore.open(tmp_path / "run", readonly=True) as reader:
        assert reader.meta("pending") == 1
        with pytest.raises(RunStoreError, match="read-only"):
            reader.set_meta("x", 1)
    store.close()


def test_existing_run_is_not_overwritten(tmp_path):
    _store(tmp_path).close()
    with pytest.raises(RunStoreError, match="already holds a run"):
        RunStore.create(tmp_path / "run", PRESETS["quick"])


def test_missing_store(tmp_path):
    with pytest.raises(RunStoreError, match="no run store"):
        RunStore.open(tmp_path)


def test_foreign_sqlite_file_is_refused(tmp_path):
    path = tmp_path / "run" / "run.sqlite"
    path.parent.mkdir()
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE songs (title TEXT)")
    conn.commit()
    conn.close()
    with pytest.raises(RunStoreError, match=r"foreign SQLite database \(application_id 0x0\)"):
        RunStore.open(tmp_path / "run")


def test_other_file_is_refused(tmp_path):
    path = tmp_path / "run" / "run.sqlite"
    path.parent.mkdir()
    for content in (b"", b"hello world, not a database at all" * 10):
        path.write_bytes(content)
        with pytest.raises(RunStoreError, match="not an SQLite database"):
            RunStore.open(tmp_path / "run")


def test_newer_schema_version_is_refused(tmp_path):
    _store(tmp_path).close()
    conn = sqlite3.connect(tmp_path / "run" / "run.sqlite")
    conn.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    conn.commit()
    conn.close()
    with pytest.raises(RunStoreError, match=f"schema version {SCHEMA_VERSION + 1}"):
        RunStore.open(tmp_path / "run")


def test_corrupted_store_gives_a_clear_error(tmp_path, capsys):
    _store(tmp_path).close()
    path = tmp_path / "run" / "run.sqlite"
    data = bytearray(path.read_bytes())
    data[100:4096] = np.random.default_rng(0).integers(0, 256, 3996, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(RunStoreError, match="corrupted run store"):
        RunStore.open(tmp_path / "run", check=True)
    with pytest.raises(SystemExit) as exit_info:  # the CLI: one line, exit status 2
        main(["runs", "show", str(tmp_path / "run")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "corrupted run store" in err and "\n" not in err


def test_truncated_store_gives_a_clear_error(tmp_path):
    store = _store(tmp_path)
    for i in range(1, 40):  # make the file several pages long
        store.set_meta(f"pad{i}", "x" * 2000)
    store.close()
    path = tmp_path / "run" / "run.sqlite"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(RunStoreError, match="corrupted run store"):
        RunStore.open(tmp_path / "run", check=True)
