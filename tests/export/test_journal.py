from pathlib import Path

import pytest

from export import journal


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    root = tmp_path / "ds"
    (root / "meta" / "episodes").mkdir(parents=True)
    (root / "data").mkdir()
    (root / "meta" / "info.json").write_text('{"total_episodes": 1}')
    (root / "meta" / "episodes" / "file-000.parquet").write_bytes(b"ep0")
    (root / "data" / "file-000.parquet").write_bytes(b"data0")
    return root


def _interrupted_session(root: Path) -> None:
    (root / "meta" / "info.json").write_text('{"total_episodes": 2}')
    (root / "meta" / "stats.json").write_text("{}")
    (root / "data" / "file-001.parquet").write_bytes(b"torn")
    (root / "tmpabc").mkdir()
    (root / "tmpabc" / "front.mp4").write_bytes(b"partial")


def test_recover_rolls_an_interrupted_session_back(dataset: Path) -> None:
    before = _tree(dataset)
    journal.begin(dataset)
    _interrupted_session(dataset)
    assert journal.recover(dataset)
    assert _tree(dataset) == before
    assert not (dataset / "tmpabc").exists()
    assert not (dataset / journal.JOURNAL).exists()


def test_committed_session_is_kept_and_recover_is_a_no_op(dataset: Path) -> None:
    journal.begin(dataset)
    _interrupted_session(dataset)
    journal.commit(dataset)
    after = _tree(dataset)
    assert not journal.recover(dataset)
    assert _tree(dataset) == after
    assert after["meta/info.json"] == b'{"total_episodes": 2}'


def test_begin_refuses_while_a_journal_is_pending(dataset: Path) -> None:
    journal.begin(dataset)
    with pytest.raises(RuntimeError, match="recover"):
        journal.begin(dataset)
