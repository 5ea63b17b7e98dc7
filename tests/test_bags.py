"""Bags of in-process runs: MCAP validity, three readers, exact read-back, info, damage, render.

One short neural run with pruning (2 s, pruned at 1 s, so ``/vsr/events`` has a message) is
recorded once per module through the CLI; the tests read it in the different ways the issue asks
for. The interrupt test runs ``vsr`` as a subprocess and signals it while it records.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vsr_evolution_pkg.analysis.bags import bag_info, read_bag, write_recording
from vsr_evolution_pkg.cli import main
from vsr_sim_pkg import ros_messages as rm
from vsr_sim_pkg.errors import VsrInputError

RUN = ["--duration", "2", "--controller", "centralized", "--prune", "weight:0.5",
       "--t-prune", "1", "--seed", "3"]  # fmt: skip
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bag of the RUN episode, recorded by ``vsr simulate --record DIR``."""
    path = tmp_path_factory.mktemp("bags") / "run"
    assert main(["simulate", *RUN, "--record", str(path), "--json"]) == 0
    return path


@pytest.fixture(scope="module")
def in_process():
    """The Recording of the same episode, kept in memory (no bag involved)."""
    import argparse

    from vsr_evolution_pkg.cli.common import add_episode_arguments, episode_from_args
    from vsr_evolution_pkg.evolution.episodes import simulate_recorded

    parser = argparse.ArgumentParser()
    add_episode_arguments(parser)
    _, rec = simulate_recorded(episode_from_args(parser.parse_args(RUN)), keep=True)
    return rec


def _mcap(bag_dir: Path) -> Path:
    files = sorted(bag_dir.glob("*.mcap"))
    assert len(files) == 1
    return files[0]


def test_bag_layout_and_doctor(bag: Path) -> None:
    """A rosbag2 v9 directory (metadata.yaml + zstd MCAP) that pymcap-cli's doctor accepts."""
    assert (bag / "metadata.yaml").is_file()
    exe = BIN / "pymcap-cli"
    if not exe.exists():
        pytest.skip("pymcap-cli is not installed")
    proc = subprocess.run([str(exe), "doctor", str(_mcap(bag))], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "passed" in proc.stdout


def test_read_with_rosbags_anyreader(bag: Path) -> None:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag], default_typestore=rm.typestore()) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics["/clock"] == "rosgraph_msgs/msg/Clock"
        assert topics["/vsr/centre"] == "geometry_msgs/msg/PointStamped"
        assert topics["/vsr/markers"] == "visualization_msgs/msg/MarkerArray"
        assert topics["/vsr/voxel_0_0/sensors"] == "vsr_interfaces/msg/VoxelSensors"
        assert topics["/vsr/state"] == "vsr_interfaces/msg/RobotState"
        n = 0
        for conn, ts, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic in ("/vsr/centre", "/vsr/state", "/vsr/voxel_0_0/sensors"):
                assert rm.stamp_to_ns(msg.header.stamp) == ts  # bag time = sim time
                assert msg.header.frame_id == "world"
            if conn.topic == "/vsr/events":
                assert msg.data == "pruning" and abs(ts / 1e9 - 1.0) < 0.02
            n += 1
        assert n == reader.message_count


def test_read_with_mcap_ros2(bag: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    seen: dict[str, int] = {}
    with _mcap(bag).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _, channel, message, decoded in reader.iter_decoded_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic == "/vsr/state":
                stamp = decoded.header.stamp
                assert stamp.sec * 10**9 + stamp.nanosec == message.log_time
                assert len(decoded.corners) == 8 * len(decoded.area_ratios) == 80
                assert decoded.step == round(message.log_time * 60 / 1e9)
            if channel.topic == "/vsr/voxel_3_0/sensors":
                assert "touch" in decoded.labels and (decoded.x, decoded.y) == (3, 0)
    assert seen["/vsr/state"] == seen["/clock"] == 122  # t = 0 and 121 steps
    assert seen["/vsr/metadata"] == 1


def test_fast_encoders_match_the_typestore(in_process) -> None:
    """The templated CDR encoders give exactly the bytes of rosbags' generic serializer."""
    rec = in_process
    for k in (0, rec.n_steps - 1):
        t = float(rec.t[k])
        assert rm.voxel_markers_cdr(t, rec.corners[k], rec.area_ratio[k]) == rm.serialize(
            rm.voxel_markers_msg(t, rec.corners[k], rec.area_ratio[k])
        )
        state = rm.stamped_msg(
            rm.ROBOT_STATE, t, k, centre_x=float(rec.centre[k, 0]),
            centre_y=float(rec.centre[k, 1]), corners=rec.corners[k].reshape(-1),
            area_ratios=rec.area_ratio[k], touch=rec.touch[k] > 0.5, actuation=rec.actuation[k],
        )  # fmt: skip
        assert rm.state_cdr(t, k, rec.centre[k], rec.corners[k], rec.area_ratio[k],
                            rec.touch[k], rec.actuation[k]) == rm.serialize(state)  # fmt: skip
        labels = ("area", "touch", "vision.0")
        sensors = rm.stamped_msg(rm.VOXEL_SENSORS, t, k, x=3, y=0, labels=list(labels),
                                 values=rec.readings[k, :3])  # fmt: skip
        codec = rm.voxel_sensors_codec(3, 0, labels)
        assert codec.encode(t, k, rec.readings[k, :3]) == rm.serialize(sensors)
        step, (values,) = codec.decode(rm.serialize(sensors))
        assert step == k and np.array_equal(values, rec.readings[k, :3])
        actuation = rm.stamped_msg(rm.ACTUATION, t, k, values=rec.actuation[k])
        assert rm.actuation_codec(10).encode(t, k, rec.actuation[k]) == rm.serialize(actuation)
        out = rec.readings[k, :8].reshape(4, 2)
        channels = rm.stamped_msg(rm.CHANNEL_MESSAGE, t, k, x=1, y=2,
                                  **dict(zip(rm.CHANNEL_DIRECTIONS, out)))  # fmt: skip
        assert rm.channels_codec(1, 2, 2).encode(t, k, *out) == rm.serialize(channels)


def test_codecs_refuse_messages_of_another_shape_naming_the_field() -> None:
    codec = rm.voxel_sensors_codec(1, 0, ("area", "touch"))
    other = rm.serialize(rm.stamped_msg(rm.VOXEL_SENSORS, 0.5, 30, x=1, y=0,
                                        labels=["area", "speed"], values=np.zeros(2)))  # fmt: skip
    with pytest.raises(
        ValueError, match=r"labels \['area', 'speed'\] \(allowed: \['area', 'touch'\]\)"
    ):
        codec.decode(other)
    short = rm.serialize(rm.stamped_msg(rm.VOXEL_SENSORS, 0.5, 30, x=1, y=0, labels=["area"],
                                        values=np.zeros(1)))  # fmt: skip
    with pytest.raises(ValueError, match=r"values has 1 values \(allowed: 2\)"):
        codec.decode(short)
    with pytest.raises(ValueError, match="not a message of this type"):
        codec.decode(b"\x00\x01\x00\x00abc")
    # another frame is the same data: accepted through the generic reader
    msg = rm.stamped_msg(rm.VOXEL_SENSORS, 0.5, 30, x=1, y=0, labels=["area", "touch"],
                         values=np.array([0.25, 1.0]))  # fmt: skip
    msg.header.frame_id = "map"
    step, (values,) = codec.decode(rm.serialize(msg))
    assert step == 30 and list(values) == [0.25, 1.0]


def test_a_format_1_bag_still_reads_exactly() -> None:
    """A bag written before vsr_interfaces (Float64MultiArray, time in data[0]) reads as it was
    recorded: tests/data holds one with the Recording of the same run, both from that version."""
    from vsr_sim_pkg.recording import Recording

    data = Path(__file__).parent / "data"
    rec, ref = read_bag(data / "format1-bag"), Recording.load(data / "format1.npz")
    for name in ("t", "centre", "corners", "area_ratio", "touch", "readings", "actuation"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(ref, name), err_msg=name)
    assert rec.events == ref.events and rec.events[0][1] == "pruning"
    assert bag_info(data / "format1-bag")["metadata"]["format"] == "1"


def test_markers_show_area_colours_and_terrain(bag: Path, in_process) -> None:
    from rosbags.highlevel import AnyReader

    from vsr_sim_pkg.render import area_colour

    with AnyReader([bag], default_typestore=rm.typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/vsr/markers"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    terrain = msgs[0].markers[0]
    assert terrain.ns == "terrain" and terrain.type == terrain.LINE_STRIP
    np.testing.assert_array_equal(rm.marker_points(terrain), in_process.terrain.points)
    last = msgs[-1].markers
    assert [m.id for m in last] == list(range(in_process.morphology.n_voxels))
    colours = area_colour(in_process.area_ratio[-1])
    for m, rgba in zip(last, colours):
        assert m.type == m.TRIANGLE_LIST and len(m.points) == 6
        np.testing.assert_allclose([m.color.r, m.color.g, m.color.b, m.color.a], rgba, atol=1e-6)


def test_terrain_has_its_own_latched_topic_repeated_every_sim_second(bag: Path, in_process
                                                                      ) -> None:  # fmt: skip
    """A viewer that seeks keeps the latest message of each topic: /vsr/terrain is there at
    t = 0 and at every keyframe (each sim second), latched as the sim node offers it."""
    from rosbags.highlevel import AnyReader

    from vsr_evolution_pkg.analysis.bags import bag_topic_qos

    with AnyReader([bag], default_typestore=rm.typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == "/vsr/terrain"]
        assert [c.msgtype for c in conns] == [rm.MARKER_ARRAY]
        got = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages(conns)]
    steps = in_process.n_steps  # 122 steps: k = 0 … 121, keyframes at k = 0, 60, 120
    times = [t for t, _ in got]
    assert times == [rm.time_ns(in_process.t[k]) for k in range(0, steps, rm.KEYFRAME_STEPS)]
    for _, msg in got:
        (line,) = msg.markers
        assert line.ns == rm.MARKER_NS_TERRAIN and line.type == line.LINE_STRIP
        np.testing.assert_array_equal(rm.marker_points(line), in_process.terrain.points)
    (qos,) = bag_topic_qos(bag)["/vsr/terrain"]
    assert qos.latched and qos.depth == 1


def test_read_back_equals_in_process_recording(bag: Path, in_process) -> None:
    rec = read_bag(bag)
    ref = in_process
    assert rec.morphology == ref.morphology and rec.morphology.name == ref.morphology.name
    assert rec.sensor_config == ref.sensor_config and rec.terrain.name == ref.terrain.name
    np.testing.assert_array_equal(rec.terrain.points, ref.terrain.points)
    for name in ("t", "centre", "corners", "area_ratio", "touch", "readings", "actuation"):
        np.testing.assert_array_equal(getattr(rec, name), getattr(ref, name), err_msg=name)
    assert rec.events == ref.events and rec.events and rec.events[0][1] == "pruning"
    summary, ref_summary = dict(rec.metadata["summary"]), dict(ref.metadata["summary"])
    summary.pop("wall_s"), ref_summary.pop("wall_s")
    assert summary == ref_summary


def test_write_recording_round_trip(tmp_path: Path, in_process) -> None:
    """A finished Recording (e.g. loaded from .npz) converts to a bag and back unchanged."""
    path = write_recording(in_process, tmp_path / "converted")
    rec = read_bag(path)
    np.testing.assert_array_equal(rec.corners, in_process.corners)
    np.testing.assert_array_equal(rec.readings, in_process.readings)
    assert rec.events == in_process.events


def test_bag_info_json(bag: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["bag", "info", str(bag), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    counts = {t["name"]: t["count"] for t in info["topics"]}
    assert counts["/vsr/state"] == 122 and counts["/vsr/events"] == 1
    assert counts["/vsr/markers"] == 123  # terrain once + one per step
    assert counts["/vsr/terrain"] == 3  # t = 0, 1 s, 2 s
    assert len([t for t in counts if t.endswith("/sensors")]) == 10
    assert info["message_count"] == sum(counts.values())
    assert info["duration_s"] == pytest.approx(121 / 60, abs=1e-6)
    meta = info["metadata"]
    assert meta["morphology_name"] == "biped-4x3" and meta["controller"] == "centralized"
    assert meta["prune"] == "weight:0.5" and meta["genome"] == "random:3"
    assert meta["terrain"] == "flat" and meta["complete"] is True
    assert isinstance(meta["theta"], list) and len(meta["theta"]) > 0
    assert meta["steps"] == 122 and meta["recording_metadata"]["summary"]["steps"] == 121
    assert main(["bag", "info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "/vsr/state" in out
    # the recorded rows told apart from the control steps (121 in the 2 s episode)
    assert "steps: 122 recorded (the placement at t = 0, then 121 control steps)" in out, out


@pytest.mark.parametrize("keep", [0, 100, 0.5])
def test_damaged_bag_is_one_line_error(bag: Path, tmp_path: Path, capsys, keep: float) -> None:
    damaged = tmp_path / "damaged"
    shutil.copytree(bag, damaged)
    mcap = _mcap(damaged)
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * keep) if isinstance(keep, float) else keep])
    for argv in (["bag", "info", str(damaged)],
                 ["render", str(damaged), "--out", str(tmp_path / "x.png")]):  # fmt: skip
        code = main(argv)
        _, err = capsys.readouterr()
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1 and mcap.name in err, err
        assert "Traceback" not in err


def test_truncated_long_bag_is_salvaged(tmp_path: Path, in_process, capsys) -> None:
    """A bag cut in the middle (a crash) still renders from its complete MCAP chunks."""
    from dataclasses import replace

    ref, reps = in_process, 15  # ~1,800 steps: several 1 MiB chunks
    span = float(ref.t[-1]) + 1 / 60
    rec = replace(ref, t=np.concatenate([ref.t + i * span for i in range(reps)]),
                  **{k: np.concatenate([getattr(ref, k)] * reps)
                     for k in ("centre", "corners", "area_ratio", "touch", "readings",
                               "actuation")})  # fmt: skip
    path = write_recording(rec, tmp_path / "long")
    mcap = _mcap(path)
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(VsrInputError, match=r"long\.mcap"):
        read_bag(path)
    part = read_bag(path, salvage=True)
    assert 0 < part.n_steps < rec.n_steps
    np.testing.assert_array_equal(part.corners, rec.corners[: part.n_steps])
    assert "readable steps" in capsys.readouterr().err
    assert main(["render", str(path), "--out", str(tmp_path / "x.png")]) == 0
    # bag info reports what is left, says where the bag is cut and exits 1 (damage), as for a
    # damaged chunk; --json the same
    capsys.readouterr()
    assert main(["bag", "info", str(path)]) == 1
    out, err = capsys.readouterr()
    assert re.search(r"^Integrity: +damaged bag .*long\.mcap.*from byte \d+ on", out, re.M), out
    assert "from byte" in err and re.search(r"^Compression: +zstd$", out, re.M), out
    assert main(["bag", "info", str(path), "--json"]) == 1
    info = json.loads(capsys.readouterr().out)
    counts = {t["name"]: t["count"] for t in info["topics"]}
    assert counts["/vsr/state"] == part.n_steps and counts["/vsr/metadata"] == 1
    assert info["metadata"]["morphology_name"] == rec.morphology.name
    assert info["duration_s"] == pytest.approx(float(part.t[-1] - part.t[0]), abs=1e-6)


def test_existing_bag_path_is_refused(bag: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["simulate", "--duration", "0.1", "--record", str(bag)]) == 2
    err = capsys.readouterr().err
    assert "exists already" in err and str(bag) in err


def test_render_from_bag(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "strip.png"
    assert main(["render", str(bag), "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 121
    assert out.stat().st_size > 0


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_recording_leaves_a_valid_bag(tmp_path: Path, sig: signal.Signals) -> None:
    """Signal ``vsr simulate --record`` mid-run: exit 130 and a closed, readable partial bag."""
    path = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [str(BIN / "vsr"), "simulate", "--duration", "600", "--record", str(path)],  # never ends
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        # a shell runs background jobs with SIGINT ignored, and Python keeps it so: undo that,
        # as the user's terminal would have it
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    mcap = tmp_path / "interrupted.partial" / "interrupted.mcap"  # until the bag is closed
    deadline = time.monotonic() + 60
    # Wait until the first chunk is on disk: the run is then well under way.
    while not (mcap.exists() and mcap.stat().st_size > 10_000) and proc.poll() is None:
        assert time.monotonic() < deadline, "the recording never started"
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert not mcap.parent.exists()  # closed: renamed to the bag's path
    info = bag_info(path)
    assert info["metadata"]["complete"] is False
    rec = read_bag(path)
    assert 1 < rec.n_steps < 36001
    np.testing.assert_array_equal(np.diff(rec.t) > 0, True)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("during", ["write", "close"])
def test_signal_inside_the_mcap_writer_waits_for_the_record(
    tmp_path: Path, in_process, sig: signal.Signals, during: str
) -> None:
    """A signal that lands inside rosbags' writer is raised only once the record is whole.

    The signal is sent from inside the writer's own ``write``/``close``, i.e. exactly where an
    unprotected ``KeyboardInterrupt`` would cut an MCAP record in two (the CI failure this guards
    against); the bag must still read back, and the previous handlers come back afterwards.
    """
    import os

    from vsr_sim_pkg.bag_writer import BagWriter, StepWriter, run_metadata
    from vsr_sim_pkg.sensors import parse_sensor_config

    rec = in_process
    sensors = parse_sensor_config(rec.sensor_config, rec.morphology)
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    path = tmp_path / "held"
    steps_written = 0
    with (
        pytest.raises(KeyboardInterrupt, match=f"signal {int(sig)}"),
        BagWriter(path, hold=(signal.SIGINT, signal.SIGTERM)) as bag,
    ):
        inner = bag._writer
        real = getattr(inner, during)

        def signalling(*args, _real=real):
            os.kill(os.getpid(), sig)  # delivered at the next bytecode: inside _real
            return _real(*args)

        writer = StepWriter(bag, sensors, rec.terrain, run_metadata(
            rec.morphology, sensors, rec.terrain, {}))  # fmt: skip
        for k in range(rec.n_steps):
            if during == "write" and k == 50:
                inner.write = signalling
            writer.step(float(rec.t[k]), rec.centre[k], rec.corners[k], rec.area_ratio[k],
                        rec.touch[k], rec.readings[k], rec.actuation[k])  # fmt: skip
            steps_written += 1
        inner.close = signalling
    assert {s: signal.getsignal(s) for s in before} == before
    back = read_bag(path)
    if during == "write":
        assert steps_written == 50  # step 50's first message was stored, then the interrupt
        assert back.n_steps == 50
    else:
        assert back.n_steps == rec.n_steps
    np.testing.assert_array_equal(back.centre, rec.centre[: back.n_steps])


def test_bag_info_prints_ros2_bag_infos_lines_for_mcap_and_sqlite3(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """`vsr bag info` starts with the lines `ros2 bag info` prints (Files, Bag size, Storage id,
    ROS Distro, Duration, Start, End, Messages, Topic information, Service), for the MCAP bag
    and for the same bag converted to sqlite3 by rosbags-convert (once "mcap (none), 0 bytes")."""
    import re

    exe = BIN / "rosbags-convert"
    if not exe.exists():
        pytest.skip("rosbags-convert is not installed")
    sqlite = tmp_path / "converted"
    subprocess.run([str(exe), "--src", str(bag), "--dst", str(sqlite), "--dst-storage",
                    "sqlite3"], check=True, capture_output=True, timeout=120)  # fmt: skip
    shapes = [
        r"Files: {13}\S+\.(mcap|db3)",
        r"Bag size: {10}\d+\.\d (B|KiB|MiB|GiB)",
        r"Storage id: {8}(mcap|sqlite3)",
        r"ROS Distro: {8}\S+",
        r"Duration: {10}\d+\.\d{9}s",
        r"Start: {13}\w{3} [ \d]\d \d{4} \d\d:\d\d:\d\d\.\d{9} \(\d+\.\d{9}\)",
        r"End: {15}\w{3} [ \d]\d \d{4} \d\d:\d\d:\d\d\.\d{9} \(\d+\.\d{9}\)",
        r"Messages: {10}\d+",
    ]
    topic = re.compile(r"(Topic information: | {19})Topic: /\S+ \| Type: \w+/msg/\w+ \| "
                       r"Count: \d+ \| Serialization Format: cdr")  # fmt: skip
    outputs = {}
    for path, storage in ((bag, "mcap"), (sqlite, "sqlite3")):
        assert main(["bag", "info", str(path)]) == 0
        lines = capsys.readouterr().out.splitlines()
        for shape, line in zip(shapes, lines):
            assert re.fullmatch(shape, line), (shape, line)
        assert lines[2].endswith(storage)
        n_topics = len(bag_info(path)["topics"])
        assert all(topic.fullmatch(line) for line in lines[8 : 8 + n_topics]), lines
        assert lines[8 + n_topics : 10 + n_topics] == ["Service:           0",
                                                       "Service information: "]  # fmt: skip
        outputs[storage] = lines
    assert outputs["mcap"][3].endswith("jazzy")
    assert outputs["mcap"][7] == outputs["sqlite3"][7]  # the same messages
    assert bag_info(sqlite)["size_bytes"] > 0
