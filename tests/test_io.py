"""drl_safety.io: atomic writes and the append-only CSV, torn records and real SIGKILLs."""

from __future__ import annotations

import csv
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from drl_safety.errors import ConfigError
from drl_safety.io import (
    AppendCsv,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    complete_prefix,
    format_value,
    write_frame_atomic,
)

COLUMNS = ("key", "note", "value")


def row(i: int) -> dict[str, object]:
    """Row ``i``: a quoted field with a comma, a quote and a newline, and a float."""
    return {"key": i, "note": f'row {i}, "q"\nline 2', "value": i / 7}


def stored(i: int) -> dict[str, str]:
    return {k: format_value(v) for k, v in row(i).items()}


def write_rows(path: Path, n: int) -> bytes:
    with AppendCsv(path, COLUMNS) as f:
        for i in range(n):
            f.append(row(i))
    return path.read_bytes()


# ---------------------------------------------------------------------------- atomic writes
def test_atomic_writes_replace_the_file_and_leave_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "a.txt"
    atomic_write_text(path, "héllo\n")
    assert path.read_bytes() == "héllo\n".encode()
    atomic_write_bytes(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    frame = pd.DataFrame({"a": [1, 2], "b": [0.1, float("inf")]})
    write_frame_atomic(frame, tmp_path / "f.csv")
    assert (tmp_path / "f.csv").read_text() == "a,b\n1,0.1\n2,inf\n"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.txt", "f.csv", "sub"]


def test_a_failed_atomic_write_keeps_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "a.txt"
    atomic_write_text(path, "old")
    with pytest.raises(RuntimeError, match="mid-write"), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("mid-write")
    assert path.read_text() == "old"

    def fail(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_format_value() -> None:
    assert format_value(0.1) == "0.1" and float(format_value(1 / 3)) == 1 / 3
    assert format_value(float("inf")) == "inf" and format_value(float("nan")) == "nan"
    assert format_value(True) == "1" and format_value(False) == "0"
    assert format_value(None) == "" and format_value(7) == "7" and format_value("x") == "x"


# ---------------------------------------------------------------------------- AppendCsv
def test_append_reopen_append(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    with AppendCsv(path, COLUMNS) as f:
        assert path.read_text() == "key,note,value\n" and f.rows == []
        f.append(row(0))
        f.append({"key": 1})  # missing columns are empty
    with AppendCsv(path, COLUMNS) as f:
        assert f.rows == [stored(0), {"key": "1", "note": "", "value": ""}]
        assert not f.dropped_torn_record
        f.append(row(2))
    with path.open(newline="") as fh:
        assert list(csv.DictReader(fh)) == [
            stored(0),
            {"key": "1", "note": "", "value": ""},
            stored(2),
        ]
    f.close()
    with pytest.raises(ValueError, match="closed"):
        f.append(row(3))


def test_rewrite_replaces_the_rows(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    write_rows(path, 3)
    with AppendCsv(path, COLUMNS) as f:
        f.rewrite([f.rows[2], f.rows[0]])
        f.append(row(5))
    assert AppendCsv(path, COLUMNS).rows == [stored(2), stored(0), stored(5)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"]


def _line(values: dict[str, str]) -> bytes:
    text = ",".join(
        '"' + v.replace('"', '""') + '"' if set(v) & set(',"\n') else v for v in values.values()
    )
    return (text + "\n").encode()


LAST = _line(stored(3))  # 3,"row 3, ""q""\nline 2",0.42857142857142855\n
#: A torn record (a write cut short) and records that are complete lines but not valid rows.
TORN = {
    "cut mid-field": LAST[:-5],
    "cut inside a quoted field, after its newline": LAST[: LAST.index(b"\n") + 1],
    "cut inside a quoted field, before its newline": LAST[: LAST.index(b'"') + 4],
    "missing final newline": LAST[:-1],
}
INVALID = {"wrong field count": b"3,only two fields\n", "bad quoting": b'3,"a"b,1.0\n'}


def test_line_helper_writes_what_append_writes(tmp_path: Path) -> None:
    assert write_rows(tmp_path / "log.csv", 4).endswith(LAST)


@pytest.mark.parametrize("kind", [*TORN, *INVALID])
def test_a_torn_last_record_is_dropped_and_the_good_rows_kept(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "log.csv"
    good = write_rows(path, 3)
    tail = TORN.get(kind) or INVALID[kind]
    with path.open("ab") as fh:
        fh.write(tail)
    # a reader that must not touch the file sees the complete records only
    assert complete_prefix(path.read_bytes()) == (good if kind in TORN else good + tail)
    with AppendCsv(path, COLUMNS) as f:
        assert f.dropped_torn_record
        assert f.rows == [stored(i) for i in range(3)]
        assert path.read_bytes() == good  # cut off on disk too
        f.append(row(3))
    assert AppendCsv(path, COLUMNS).rows == [stored(i) for i in range(4)]


def test_a_bad_record_before_the_end_is_corruption_not_a_torn_write(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    good = write_rows(path, 2)
    path.write_bytes(good + b"x,y\n" + good.split(b"\n", 1)[1])
    with pytest.raises(ConfigError, match="corrupt") as err:
        AppendCsv(path, COLUMNS)
    assert str(path) in str(err.value) and "record 4" in str(err.value)


def test_header_mismatch_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "foreign.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match="not a file of this format") as err:
        AppendCsv(path, COLUMNS)
    assert str(path) in str(err.value) and "key, note, value" in str(err.value)
    with pytest.raises(ConfigError, match=r"not a log of v2 \(expected.*\); pick another"):
        AppendCsv(path, COLUMNS, kind="log of v2", hint="; pick another")
    assert path.read_text() == "a,b\n1,2\n"  # untouched


# ---------------------------------------------------------------------------- real crashes
CHILD = """
import sys
from drl_safety.io import AppendCsv
path, size = sys.argv[1], int(sys.argv[2])
f = AppendCsv(path, ("key", "note", "value"))
i = len(f.rows)
print("ready", flush=True)
while True:
    print(i + 1, flush=True)  # appends begun, counted before the append
    f.append({"key": i, "note": f"{i}," + '"x"\\n' * size, "value": i / 7})
    i += 1
"""


def _check_file(path: Path, begun: int, size: int) -> int:
    """Every row in the file complete and in order, begun - 1 or begun of them; returns n."""
    with AppendCsv(path, COLUMNS) as f:
        rows = f.rows
    assert len(rows) in (begun - 1, begun), (len(rows), begun)
    for i, r in enumerate(rows):
        assert r == {"key": str(i), "note": f"{i}," + '"x"\n' * size, "value": repr(i / 7)}
    with path.open(newline="") as fh:
        assert len(list(csv.reader(fh))) == len(rows) + 1  # header + rows, nothing partial
    return len(rows)


def test_sigkill_at_random_instants_never_leaves_a_partial_row(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    rng = random.Random(8)
    size = 2000  # rows of ~10 kB: a kill can land inside a write as well as in fsync
    total = 0
    for _ in range(5):
        # Unbuffered bytes: a buffered readline could swallow the child's first "begun" line,
        # which communicate() (reading the raw pipe) then never sees.
        proc = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(path), str(size)],
            stdout=subprocess.PIPE,
            bufsize=0,
        )
        assert proc.stdout is not None and proc.stdout.readline() == b"ready\n"
        time.sleep(rng.uniform(0.02, 0.3))
        proc.send_signal(signal.SIGKILL)
        raw, _ = proc.communicate(timeout=30)
        out = raw.decode()
        begun = int(out.split()[-1]) if out.split() else total
        assert begun > total or not out.split()
        total = _check_file(path, begun, size)
    assert total > 5
    with AppendCsv(path, COLUMNS) as f:  # reopening and appending continues cleanly
        f.append({"key": total, "note": f"{total}," + '"x"\n' * size, "value": total / 7})
    assert _check_file(path, total + 1, size) == total + 1


def test_atomic_files_get_the_usual_permissions(tmp_path: Path) -> None:
    import os
    import stat

    from drl_safety.io import atomic_write_text

    target = tmp_path / "x.txt"
    atomic_write_text(target, "a")
    plain = tmp_path / "y.txt"
    plain.write_text("a")
    assert stat.S_IMODE(os.stat(target).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)
