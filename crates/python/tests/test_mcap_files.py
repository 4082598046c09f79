"""The MCAP files the command line writes, read by the official `mcap` reader.

The reader is the independent oracle for the file format: every CRC the
file carries (data section and chunks where computed, attachments, summary)
is checked with
`validate_crcs=True`, for the iteration log and the animation with every
compression, and for a log `sbcd recover` rewrites. Every message of
every task's files decodes against the schema in the file: the
well-known topics with the official protobuf support (`mcap-protobuf-support`,
built from the file's own `FileDescriptorSet`), the custom ones as JSON
validated by `jsonschema`. `.ci/run` installs them; the command line is
`target/release/sbcd` of this checkout (or `$SBCD_CLI`).
"""

import json
import os
import subprocess
from pathlib import Path

import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="`pip install mcap` to run this test")
from mcap.stream_reader import StreamReader  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
CLI = Path(os.environ.get("SBCD_CLI", ROOT / "target" / "release" / "sbcd"))


# One task per robot and per kind of surface the scene draws (ground, bounded treads, a rail, a wall):
# the writers are the same for every task, and a solve per task would add about two minutes.
TASKS = ["walk", "stairs", "trot", "gap-with-rail", "gap-with-wall"]


def solve_with_logs(task, compression, tmp_path):
    if not CLI.exists():
        pytest.fail(f"{CLI} is missing: build it with `cargo build --release --bin sbcd`")
    log = tmp_path / f"{task}-{compression}.mcap"
    animation = tmp_path / f"{task}-{compression}-animation.mcap"
    args = [str(CLI), "solve", str(ROOT / "data" / "tasks" / f"{task}.json"),
            "--mcap", str(log), "--animation", str(animation),
            "--log-compression", compression]
    done = subprocess.run(args, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return log, animation


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
def test_every_crc_validates_in_the_official_reader(compression, tmp_path):
    """A linear read with validate_crcs=True checks every record's CRC and finds no fault."""
    log, animation = solve_with_logs("walk", compression, tmp_path)
    recovered = tmp_path / "recovered.mcap"
    done = subprocess.run([str(CLI), "recover", str(log), "--out", str(recovered)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for path in [log, animation, recovered]:
        with open(path, "rb") as f:
            records = list(StreamReader(f, validate_crcs=True).records)
        assert sum(type(r).__name__ == "DataEnd" for r in records) == 1, path
        with open(path, "rb") as f:
            reader = mcap_reader.make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            messages = sum(1 for _ in reader.iter_messages())
        assert summary is not None and messages == summary.statistics.message_count, path
        with open(path, "rb") as f:
            linear = sum(1 for _ in mcap_reader.NonSeekingReader(f, validate_crcs=True).iter_messages())
        assert linear == messages, path


@pytest.mark.parametrize("task", TASKS)
def test_every_message_decodes_against_its_schema(task, tmp_path):
    """Protobuf messages decode with the file's own descriptors and hold nothing their schema lacks; JSON messages validate."""
    decoder = pytest.importorskip("mcap_protobuf.decoder", reason="`pip install mcap-protobuf-support`")
    jsonschema = pytest.importorskip("jsonschema", reason="`pip install jsonschema`")
    log, animation = solve_with_logs(task, "zstd", tmp_path)
    factory = decoder.DecoderFactory()
    for path in [log, animation]:
        encodings = set()
        with open(path, "rb") as f:
            for schema, channel, message in mcap_reader.make_reader(f, validate_crcs=True).iter_messages():
                encodings.add((channel.topic, schema.name, channel.message_encoding))
                where = f"{path.name} {channel.topic} at {message.log_time}"
                if channel.message_encoding == "protobuf":
                    assert schema.encoding == "protobuf" and schema.name.startswith("foxglove."), where
                    decoded = factory.decoder_for("protobuf", schema)(message.data)
                    assert type(decoded).DESCRIPTOR.full_name == schema.name, where
                    # Encoding back without unknown fields gives the same bytes: nothing unread.
                    decoded.DiscardUnknownFields()
                    assert decoded.SerializeToString() == message.data, where
                else:
                    assert (schema.encoding, channel.message_encoding) == ("jsonschema", "json"), where
                    assert schema.name.startswith("sbcd."), where
                    jsonschema.validate(json.loads(message.data), json.loads(schema.data))
        well_known = {name for _, name, encoding in encodings if encoding == "protobuf"}
        assert "foxglove.SceneUpdate" in well_known, (path, encodings)
