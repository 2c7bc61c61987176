"""`recover_log` against the messages that were written: a log cut anywhere gives back exactly the messages of
its whole chunks, in order; a chunk with a flipped bit is skipped and the rest kept; the output is indexed and
the stock mcap reader opens it; a complete log comes back whole."""

from __future__ import annotations

from pathlib import Path

import orjson
import pytest
from mcap.reader import make_reader

from quadcal.errors import InputError, LogError
from quadcal.record.recover import recover_log
from quadcal.record.writer import Recorder

N_MESSAGES = 3000


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    """A finished log of N_MESSAGES numbered messages in small chunks, and the messages themselves."""
    path = tmp_path_factory.mktemp("recover") / "run.mcap"
    messages = [{"i": i, "x": [i * 0.5, -i]} for i in range(N_MESSAGES)]
    with Recorder(path, metadata={"run": {"command": "\"test\""}}, chunk_size_bytes=4096) as rec:
        rec.add_channel("/n", "test.N", {"type": "object"})
        for i, msg in enumerate(messages):
            rec.write("/n", 1_000_000 * (i + 1), msg)
    return path, messages


def _stock(path: Path) -> tuple[list[dict], dict[str, dict[str, str]], int]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [orjson.loads(m.data) for _, _, m in reader.iter_messages(log_time_order=False)]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        assert summary is not None and summary.statistics.message_count == len(msgs)
        assert len(summary.chunk_indexes) >= 1
        return msgs, meta, len(summary.chunk_indexes)


def test_a_complete_log_comes_back_whole(written, tmp_path: Path) -> None:
    path, messages = written
    result = recover_log(path, tmp_path / "out.mcap")
    msgs, meta, _ = _stock(tmp_path / "out.mcap")
    assert msgs == messages and meta == {"run": {"command": "\"test\""}}
    assert result.complete and result.messages == N_MESSAGES and result.chunks_skipped == 0


@pytest.mark.parametrize("fraction", [0.05, 0.3, 0.5, 0.77, 0.93])
def test_a_log_cut_anywhere_gives_back_a_prefix_of_what_was_written(written, tmp_path: Path, fraction) -> None:
    path, messages = written
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    result = recover_log(cut, tmp_path / "out.mcap")
    msgs, meta, _ = _stock(tmp_path / "out.mcap")
    assert not result.complete and result.messages == len(msgs) > 0
    assert msgs == messages[: len(msgs)]  # nothing reordered, altered or invented
    assert len(msgs) > fraction * N_MESSAGES - 300  # at most the cut chunk (~4 KiB, < 300 messages) is lost
    assert meta == {"run": {"command": "\"test\""}}


def test_a_chunk_with_a_flipped_bit_is_skipped_and_the_rest_kept(written, tmp_path: Path) -> None:
    path, messages = written
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[3]
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0x10  # inside the chunk's records
    flipped = tmp_path / "flipped.mcap"
    flipped.write_bytes(bytes(data))
    result = recover_log(flipped, tmp_path / "out.mcap")
    msgs, _, _ = _stock(tmp_path / "out.mcap")
    assert result.chunks_skipped == 1
    lost = [m for m in messages if m not in msgs]
    numbers = [m["i"] for m in lost]
    assert 0 < len(lost) < 300 and numbers == list(range(numbers[0], numbers[-1] + 1))  # one chunk's worth
    assert [m for m in messages if m in msgs] == msgs


def test_refusals(written, tmp_path: Path) -> None:
    path, _ = written
    with pytest.raises(InputError, match="output is the input"):
        recover_log(path, path)
    (tmp_path / "taken.mcap").write_bytes(b"mine")
    with pytest.raises(InputError, match="output exists"):
        recover_log(path, tmp_path / "taken.mcap")
    assert (tmp_path / "taken.mcap").read_bytes() == b"mine"
    (tmp_path / "text.mcap").write_text("not a log")
    with pytest.raises(LogError, match="not an MCAP file"):
        recover_log(tmp_path / "text.mcap", tmp_path / "new.mcap")
    assert not (tmp_path / "new.mcap").exists()
