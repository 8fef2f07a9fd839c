import json

import pytest

from stella_bench import DataFileError, Manifest, SequenceEntry, open_dataset, verify_dataset, write_manifest
from stella_bench.data.dataset import MANIFEST_NAME, read_manifest, sha256_file

SHA = "0" * 64


def test_open_dataset_iterates_and_filters_by_split(dataset_dir):
    ds = open_dataset(dataset_dir)
    assert len(ds) == 3 and [e.name for e in ds] == ["seq_000", "seq_001", "seq_002"]
    assert [e.name for e in ds.sequences("val")] == ["seq_001"]
    assert len(ds.sequences("all")) == 3 and len(ds.sequences()) == 3
    with ds.open("seq_002") as seq:
        assert seq.attrs["split"] == "test"
    with pytest.raises(ValueError, match=r"split must be one of 'train', 'val', 'test', 'all'; got 'dev'"):
        ds.sequences("dev")
    with pytest.raises(ValueError, match=r"no sequence 'seq_009'"):
        ds.entry("seq_009")


def test_manifest_records_provenance_and_hashes(dataset_dir):
    data = json.loads((dataset_dir / MANIFEST_NAME).read_text())
    assert {"name", "preset", "generator", "generator_version", "params", "seed", "sequences"} <= set(data)
    first = data["sequences"][0]
    assert first == {
        "name": "seq_000",
        "file": "seq_000.h5",
        "split": "train",
        "sha256": sha256_file(dataset_dir / "seq_000.h5"),
    }


def test_manifest_round_trip_and_same_bytes(dataset_dir, tmp_path):
    manifest = read_manifest(dataset_dir)
    write_manifest(tmp_path, manifest)
    assert (tmp_path / MANIFEST_NAME).read_bytes() == (dataset_dir / MANIFEST_NAME).read_bytes()


def test_sha256_of_a_known_content(tmp_path):
    path = tmp_path / "abc"
    path.write_bytes(b"abc")  # the FIPS 180-2 test vector
    assert sha256_file(path) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def test_verify_passes_on_an_intact_data_set(dataset_dir):
    assert verify_dataset(dataset_dir) == []


def test_verify_detects_one_changed_byte_and_a_missing_file(dataset_dir):
    path = dataset_dir / "seq_001.h5"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    (dataset_dir / "seq_002.h5").unlink()
    problems = verify_dataset(dataset_dir)
    assert [(p.file, p.problem) for p in problems] == [("seq_001.h5", "changed"), ("seq_002.h5", "missing")]


@pytest.mark.parametrize("file", ["../x.h5", "/etc/passwd", "a/../../x.h5", "C:\\x.h5", "..\\x.h5"])
def test_manifest_naming_a_file_outside_the_folder_is_refused(dataset_dir, file):
    data = json.loads((dataset_dir / MANIFEST_NAME).read_text())
    data["sequences"][0]["file"] = file
    (dataset_dir / MANIFEST_NAME).write_text(json.dumps(data))
    with pytest.raises(DataFileError, match="must be a relative path inside the data set folder"):
        open_dataset(dataset_dir)


def test_manifest_link_leading_outside_is_refused(dataset_dir, tmp_path):
    outside = tmp_path / "outside.h5"
    outside.write_bytes(b"x")
    (dataset_dir / "link.h5").symlink_to(outside)
    data = json.loads((dataset_dir / MANIFEST_NAME).read_text())
    data["sequences"][0]["file"] = "link.h5"
    (dataset_dir / MANIFEST_NAME).write_text(json.dumps(data))
    with pytest.raises(DataFileError, match=r"'link\.h5' leads outside the data set folder"):
        open_dataset(dataset_dir)


def test_sequence_entry_rules():
    with pytest.raises(ValueError, match=r"split of sequence 'a' must be one of"):
        SequenceEntry("a", "a.h5", "dev", SHA)
    with pytest.raises(ValueError, match="must be 64 hex digits"):
        SequenceEntry("a", "a.h5", "test", "abc")
    with pytest.raises(ValueError, match=r"sequence name\(s\) \['a'\] more than once"):
        Manifest(
            "d", "g", "0", [SequenceEntry("a", "a.h5", "test", SHA), SequenceEntry("a", "b.h5", "test", SHA)]
        )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", r"manifest\.json: not valid JSON"),
        ("[]", r"manifest must be a JSON object"),
        (
            '{"format_version": 1, "name": "x"}',
            r"manifest lacks key\(s\) \['generator', 'generator_version', 'sequences'\]",
        ),
        ('{"format_version": 99}', r"manifest format_version must be 1; got 99"),
    ],
)
def test_bad_manifest(tmp_path, text, message):
    (tmp_path / MANIFEST_NAME).write_text(text)
    with pytest.raises(DataFileError, match=message):
        open_dataset(tmp_path)


def test_folder_without_manifest_and_missing_folder(tmp_path):
    with pytest.raises(DataFileError, match=r"not a data set: no manifest\.json"):
        open_dataset(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        open_dataset(tmp_path / "absent")
