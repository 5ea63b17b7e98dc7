"""Bags as Jazzy's rosbag2 writes them, with every MCAP checksum, and damage always found.

One long in-process recording (several 1 MiB chunks) is written once per module; the tests flip
bits in copies of it and check that every flip is found, located, refused in one line or
salvaged with a warning, and never ends in a traceback.
"""

from __future__ import annotations

import re
import shutil
import struct
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from vsr_evolution_pkg.analysis.bags import bag_info, read_bag, write_recording
from vsr_evolution_pkg.cli import main
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.rosbag2_mcap import check_mcap, salvage_mcap

RUN = ["--duration", "2", "--controller", "centralized", "--prune", "weight:0.5",
       "--t-prune", "1", "--seed", "5"]  # fmt: skip


@pytest.fixture(scope="module")
def recording():
    import argparse

    from vsr_evolution_pkg.cli.common import add_episode_arguments, episode_from_args
    from vsr_evolution_pkg.evolution.episodes import simulate_recorded

    parser = argparse.ArgumentParser()
    add_episode_arguments(parser)
    _, rec = simulate_recorded(episode_from_args(parser.parse_args(RUN)), keep=True)
    return rec


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory: pytest.TempPathFactory, recording):
    """(bag dir, its Recording): the 2 s run repeated 8 times, so the MCAP holds 3+ chunks."""
    reps, span = 8, float(recording.t[-1]) + 1 / 60
    rec = replace(recording, t=np.concatenate([recording.t + i * span for i in range(reps)]),
                  **{k: np.concatenate([getattr(recording, k)] * reps)
                     for k in ("centre", "corners", "area_ratio", "touch", "readings",
                               "actuation")})  # fmt: skip
    path = write_recording(rec, tmp_path_factory.mktemp("integrity") / "long")
    return path, rec


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory, recording) -> Path:
    return write_recording(recording, tmp_path_factory.mktemp("integrity") / "short")


def _mcap(bag: Path) -> Path:
    (file,) = sorted(bag.glob("*.mcap"))
    return file


def _chunks(file: Path) -> list[tuple[int, int]]:
    """(start, end) byte offsets of each chunk's compressed data, from the file's summary."""
    from mcap.reader import make_reader

    with file.open("rb") as f:
        summary = make_reader(f).get_summary()
    spans = []
    for index in summary.chunk_indexes:
        # chunk record: opcode, length, start, end, size, crc, compression string, data length
        head = 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(index.compression) + 8
        start = index.chunk_start_offset + head
        spans.append((start, start + index.compressed_size))
    return spans


def _flipped(bag: Path, dest: Path, position: int, bit: int) -> Path:
    shutil.copytree(bag, dest)
    file = _mcap(dest)
    data = bytearray(file.read_bytes())
    data[position] ^= 1 << bit
    file.write_bytes(bytes(data))
    return dest


def test_a_bag_is_jazzy_rosbag2_with_crcs_qos_and_sequences(short_bag: Path) -> None:
    """metadata.yaml names jazzy and the offered QoS (the run description latched), every
    chunk and the summary carry a CRC, and each channel's sequence counts 1, 2, …"""
    from mcap.reader import make_reader

    info = yaml.safe_load((short_bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy" and info["version"] == 9
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"]
              for t in info["topics_with_message_count"]}  # fmt: skip
    assert topics["/vsr/metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    state_qos = topics["/vsr/state"]["offered_qos_profiles"][0]
    assert state_qos["reliability"] == "reliable" and state_qos["durability"] == "volatile"
    assert all(t["type_description_hash"].startswith("RIHS01_") for t in topics.values())
    with _mcap(short_bag).open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert all(c.metadata["offered_qos_profiles"] for c in summary.channels.values())
        sequences: dict[int, list[int]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            sequences.setdefault(channel.id, []).append(message.sequence)
    for seq in sequences.values():
        assert seq == list(range(1, len(seq) + 1))
    data = _mcap(short_bag).read_bytes()
    summary_crc = struct.unpack("<I", data[-8 - 4 : -8])[0]
    assert summary_crc != 0
    assert check_mcap(_mcap(short_bag)).ok and bag_info(short_bag)["integrity"] == "intact"


def test_a_bag_is_written_into_a_partial_directory_and_renamed(tmp_path: Path, recording) -> None:
    """While it is written a bag lives in <bag>.partial; its path appears only when whole."""
    from vsr_sim_pkg.bag_writer import BagWriter

    path = tmp_path / "atomic"
    with BagWriter(path) as bag:
        from vsr_sim_pkg import ros_messages as rm

        bag.write(rm.topic("clock"), rm.clock_msg(0.0), 0.0)
        assert not path.exists() and (tmp_path / "atomic.partial" / "atomic.mcap").is_file()
    assert path.is_dir() and not (tmp_path / "atomic.partial").exists()
    (tmp_path / "again.partial").mkdir()
    with pytest.raises(VsrInputError, match=r"again\.partial.*exists already"):
        BagWriter(tmp_path / "again")
    with pytest.raises(VsrInputError, match="never closed"):
        read_bag(tmp_path / "again")


def test_a_damaged_chunk_is_named_and_the_others_salvaged(
    long_bag, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    bag, rec = long_bag
    spans = _chunks(_mcap(bag))
    assert len(spans) >= 3
    start, end = spans[1]
    damaged = _flipped(bag, tmp_path / "chunk2", (start + end) // 2, 3)
    with pytest.raises(VsrInputError, match=r"chunk 2 \(at byte \d+\)") as err:
        read_bag(damaged)
    assert "\n" not in str(err.value)
    part = read_bag(damaged, salvage=True)
    assert "chunk 2" in capsys.readouterr().err
    assert 0 < part.n_steps < rec.n_steps
    # every salvaged step is a step of the original (its time to the step clock's round-off)
    index = np.abs(rec.t[None, :] - part.t[:, None]).argmin(axis=1)
    np.testing.assert_allclose(rec.t[index], part.t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(rec.corners[index], part.corners)
    np.testing.assert_array_equal(rec.readings[index], part.readings)
    messages, integrity = salvage_mcap(_mcap(damaged))
    assert integrity.damaged_chunks == [2] and messages
    # the CLI: info reports (exit 1), render and analyze salvage with the warning
    assert main(["bag", "info", str(damaged)]) == 1
    out, err = capsys.readouterr()
    assert re.search(r"^Integrity: +damaged bag", out, re.MULTILINE) and "chunk 2" in err
    # the run block is the recorder's; beside it, what can be read now
    assert re.search(r"^ +complete: True \(when it was recorded\)$", out, re.MULTILINE), out
    steps = re.search(r"^ +steps: (\d+) recorded .*; (\d+) readable \(the bag is damaged\)$", out,
                      re.MULTILINE)  # fmt: skip
    assert steps and int(steps[1]) == rec.n_steps and int(steps[2]) == part.n_steps, out
    assert main(["render", str(damaged), "--out", str(tmp_path / "x.png")]) == 0
    assert "chunk 2" in capsys.readouterr().err


@settings(max_examples=120, derandomize=True, database=None)
@given(where=st.floats(0, 1, exclude_max=True), bit=st.integers(0, 7))
def test_every_single_bit_flip_is_detected(short_bag: Path, tmp_path_factory, where, bit) -> None:
    """Anywhere in the file (header, chunk, indexes, summary, footer): check_mcap finds it, and
    the readers refuse it in one line or salvage with a warning; no traceback."""
    size = _mcap(short_bag).stat().st_size
    position = int(where * size)
    damaged = _flipped(short_bag, tmp_path_factory.mktemp("flip") / "bag", position, bit)
    integrity = check_mcap(_mcap(damaged))
    assert not integrity.ok, f"flip of bit {bit} at byte {position} of {size} went unnoticed"
    try:
        read_bag(damaged)
    except VsrInputError as exc:
        assert "\n" not in str(exc)
    else:
        pytest.fail(f"read_bag accepted a bag with a flip at byte {position}")


@settings(max_examples=40, derandomize=True, database=None)
@given(where=st.floats(0, 1, exclude_max=True), bit=st.integers(0, 7))
def test_every_flip_inside_a_chunk_names_that_chunk(long_bag, tmp_path_factory, where, bit) -> None:
    bag, _ = long_bag
    spans = _chunks(_mcap(bag))
    total = sum(e - s for s, e in spans)
    offset = int(where * total)
    number = 1
    for s, e in spans:
        if offset < e - s:
            break
        offset -= e - s
        number += 1
    damaged = _flipped(bag, tmp_path_factory.mktemp("chunkflip") / "bag", s + offset, bit)
    assert check_mcap(_mcap(damaged)).damaged_chunks == [number]


@pytest.mark.parametrize("text", ["- a\n- list\n", "\x00\x01binary\xff", "key: [unclosed\n", ""])
def test_a_garbage_metadata_yaml_is_salvaged_or_refused_in_one_line(
    short_bag: Path, tmp_path: Path, text: str, capsys: pytest.CaptureFixture
) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(short_bag, bag)
    (bag / "metadata.yaml").write_bytes(text.encode("latin-1"))
    for argv in (["render", str(bag), "--out", str(tmp_path / "x.png")],
                 ["analyze", str(bag), "--out", str(tmp_path / "a"), "--windows", "0:1,1:2"],
                 ["bag", "info", str(bag)]):  # fmt: skip
        code = main(argv)
        out, err = capsys.readouterr()
        assert "Traceback" not in err
        assert code in ((1,) if argv[0] == "bag" else (0, 2)), (argv, code, err)
        lines = err.strip().splitlines()
        assert all(line.startswith(("vsr: warning:", "vsr: error:")) for line in lines), err
        assert sum(line.startswith("vsr: error:") for line in lines) == (code == 2), err
    # bag info reports the damage (exit 1) and the run from the intact MCAP
    assert re.search(r"^Integrity: +damaged bag .*pass their CRC checks", out, re.M), out
    assert re.search(r"^vsr run: +morphology_name: biped-4x3$", out, re.M), out
