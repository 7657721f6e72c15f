"""Hostile packs and HDF5 files (issue 11): refused in one line before anything is read
or written, never a traceback, never zeros for a missing chunk, never a bomb inflated.

Every crafted pack gets a fresh .sha256 (as an attacker would write one), so what is
tested is the reader's own checks of the zip against the version's layout and hashes.
"""

from __future__ import annotations

import hashlib
import json
import stat
import struct
import zipfile
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import google_crc32c
import h5py
import numpy as np
import pytest
from bombs import saeda_peak_rss, traced_peak, zstd_frame_without_size
from cli_checks import refused
from dataset_helpers import build_dataset
from typer.testing import CliRunner

from saeda_collect.cli.main import app
from saeda_collect.dataset.hdf5 import ROOT_ATTR, SESSION_ATTR

runner = CliRunner()
Items = dict[str, bytes]


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict[str, Any]:
    """One tagged single-session dataset (8 s: 8 one-second chunks per array), its pack and its export."""
    root = tmp_path_factory.mktemp("made")
    path, _ = build_dataset(root, ["tiles"], 8.0)
    pack, h5 = root / "ds.zarr.zip", root / "ds.h5"
    assert runner.invoke(app, ["dataset", "pack", f"{path}@1.0.0", "--out", str(pack)]).exit_code == 0
    assert runner.invoke(app, ["dataset", "export", f"{path}@1.0.0", "--out", str(h5)]).exit_code == 0
    with zipfile.ZipFile(pack) as z:
        sid = next(n.split("/")[1] for n in z.namelist() if n.startswith("sessions/") and n.count("/") == 2)
    return {"pack": pack, "h5": h5, "sid": sid}


# Packs: crafting helpers.


def entries(pack: Path) -> Items:
    with zipfile.ZipFile(pack) as z:
        return {info.filename: z.read(info) for info in z.infolist()}


def rehash(pack: Path) -> Path:
    """Write the .sha256 that matches `pack` as it now is."""
    pack.with_name(pack.name + ".sha256").write_text(f"{hashlib.sha256(pack.read_bytes()).hexdigest()}  {pack.name}\n")
    return pack


def write_pack(out: Path, items: Iterable[tuple[str | zipfile.ZipInfo, bytes]]) -> Path:
    """A pack of exactly these entries, with a matching .sha256 beside it."""
    with zipfile.ZipFile(out, "w") as z:
        for name, data in items:
            z.writestr(name, data)
    return rehash(out)


def crafted(made: dict[str, Any], tmp_path: Path, change: Callable[[Items, str], None]) -> Path:
    items = entries(made["pack"])
    change(items, f"sessions/{made['sid']}")
    return write_pack(tmp_path / "crafted.zarr.zip", items.items())


def edit_json(items: Items, key: str, edit: Callable[[dict[str, Any]], None]) -> None:
    doc = json.loads(items[key])
    edit(doc)
    items[key] = json.dumps(doc).encode()


def drop(items: Items, prefix: str) -> None:
    for key in [k for k in items if k.startswith(prefix)]:
        del items[key]


def deflated(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.compress_type = zipfile.ZIP_DEFLATED
    return info


def symlink(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.create_system = 3  # unix: the mode lives in the high 16 bits
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


def commands(pack: Path, sid: str, tmp_path: Path) -> dict[str, list[Any]]:
    return {
        "info": ["dataset", "info", pack],
        "verify": ["dataset", "verify", pack],
        "review": ["review", pack, "--session", sid, "--out", tmp_path / "x.rrd"],
        "repack": ["dataset", "pack", pack, "--out", tmp_path / "again.zarr.zip"],
    }


# 1. Checked against its own hashes: a missing chunk is an error naming session, array and chunk.


@pytest.mark.train
def test_a_pack_missing_a_chunk_is_refused_by_every_reader(made, tmp_path):
    """`train` on a pack with a missing chunk trained on zeros: now no reader opens it."""
    pack = crafted(made, tmp_path, lambda items, s: items.pop(f"{s}/lidar/frames/c/3/0/0"))
    names = [made["sid"], "lidar/frames", "chunk 3", "missing"]
    for args in commands(pack, made["sid"], tmp_path).values():
        refused(args, names)
    refused(["train", pack, "--out", tmp_path / "run"], names)
    assert not (tmp_path / "run").exists() and not (tmp_path / "again.zarr.zip").exists()


def test_chunk_data_that_differs_from_its_hash_is_refused_when_read(made, tmp_path):
    """Chunk 2's bytes stored as chunk 3 decode cleanly: only the version's hash tells."""
    pack = crafted(made, tmp_path, lambda items, s: items.update({f"{s}/lidar/frames/c/3/0/0": items[f"{s}/lidar/frames/c/2/0/0"]}))
    refused(commands(pack, made["sid"], tmp_path)["review"], [made["sid"], "lidar/frames", "chunk 3", "sha256"])


def test_an_undecodable_chunk_is_refused_when_read(made, tmp_path):
    pack = crafted(made, tmp_path, lambda items, s: items.update({f"{s}/radar/frames/c/1/0/0": b"not zstd at all"}))
    cmds = commands(pack, made["sid"], tmp_path)
    refused(cmds["review"], [made["sid"], "radar/frames", "chunk 1", "unreadable"])
    result = runner.invoke(app, [str(a) for a in cmds["verify"]])  # verify lists each damaged chunk, then sums up
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert f"sessions/{made['sid']}/radar/frames chunk 1: unreadable" in result.output


def test_a_damaged_pack_or_one_without_its_sha256_is_refused_at_open(made, tmp_path):
    pack = tmp_path / "damaged.zarr.zip"
    data = bytearray(made["pack"].read_bytes())
    data[len(data) // 2] ^= 0x01
    pack.write_bytes(bytes(data))
    (tmp_path / "damaged.zarr.zip.sha256").write_text(made["pack"].with_name(made["pack"].name + ".sha256").read_text())
    refused(commands(pack, made["sid"], tmp_path)["review"], [str(pack), "sha256", "damaged"])
    (tmp_path / "damaged.zarr.zip.sha256").unlink()
    refused(["dataset", "info", pack], [str(pack), "damaged.zarr.zip.sha256"])


def test_a_pack_checks_cleanly_and_reads_back(made, tmp_path):
    for name, args in commands(made["pack"], made["sid"], tmp_path).items():
        result = runner.invoke(app, [str(a) for a in args])
        assert result.exit_code == 0, (name, result.output)


# 2. Decompression bombs: declared sizes are checked against the arrays before anything is inflated.


def test_a_chunk_entry_inflating_beyond_its_chunk_is_refused_before_reading(made, tmp_path):
    key = f"sessions/{made['sid']}/lidar/frames/c/0/0/0"
    items = entries(made["pack"])
    del items[key]
    pack = write_pack(tmp_path / "bomb.zarr.zip", [*items.items(), (deflated(key), bytes(64 << 20))])
    assert pack.stat().st_size < 1 << 20  # 64 MiB of zeros declared, well under 1 MiB stored
    out = refused(commands(pack, made["sid"], tmp_path)["review"], [key, "67108864 bytes"])
    assert "3264" in out  # what one chunk of 17 frames of 6x16 uint16 can hold, before codec overhead


def test_a_metadata_entry_over_its_limit_is_refused_before_reading(made, tmp_path):
    key = f"sessions/{made['sid']}/zarr.json"
    items = entries(made["pack"])
    padded = items.pop(key) + b" " * (40 << 20)  # still valid JSON
    pack = write_pack(tmp_path / "bomb.zarr.zip", [*items.items(), (deflated(key), padded)])
    refused(["dataset", "info", pack], [key, "MiB"])


# 3. Entries that name a path outside the pack, or are links, or are not part of the version.


@pytest.mark.parametrize(
    ("entry", "why"),
    [
        (zipfile.ZipInfo("../evil.txt"), "'../evil.txt'"),
        (zipfile.ZipInfo("/etc/evil.txt"), "'/etc/evil.txt'"),
        (zipfile.ZipInfo("sessions\\evil.txt"), "evil.txt"),
        (symlink("sessions/linked"), "symbolic link"),
        (zipfile.ZipInfo("sessions/stray.bin"), "'sessions/stray.bin'"),
        (zipfile.ZipInfo("zarr.json"), "appears twice"),
    ],
    ids=["dotdot", "absolute", "backslash", "symlink", "stray", "duplicate"],
)
@pytest.mark.filterwarnings("ignore:Duplicate name")
def test_entries_outside_the_version_are_refused_and_never_repacked(made, tmp_path, entry, why):
    pack = write_pack(tmp_path / "crafted.zarr.zip", [*entries(made["pack"]).items(), (entry, b"/etc/passwd")])
    cmds = commands(pack, made["sid"], tmp_path)
    refused(cmds["repack"], [str(pack), why])
    assert not list(tmp_path.glob("*again*")) and not list(tmp_path.glob(".*partial"))
    refused(cmds["info"], [str(pack), why])


def test_a_chunk_beyond_the_arrays_shape_is_refused(made, tmp_path):
    pack = crafted(made, tmp_path, lambda items, s: items.update({f"{s}/lidar/frames/c/99/0/0": items[f"{s}/lidar/frames/c/0/0/0"]}))
    refused(["dataset", "info", pack], [f"{made['sid']}/lidar/frames/c/99/0/0"])


# 4. Broken structure: one line naming the entry or field, for every reader.


def edit_meta(array: str, edit: Callable[[dict[str, Any]], None]) -> Callable[[Items, str], None]:
    """Edit the zarr.json of `array` ("" for the session group) of the session."""
    return lambda items, s: edit_json(items, f"{s}/{array}/zarr.json" if array else f"{s}/zarr.json", edit)


def set_dim(field: str, axis: int, value: int) -> Callable[[dict[str, Any]], None]:
    return lambda d: (d["chunk_grid"]["configuration"]["chunk_shape"] if field == "chunks" else d["shape"]).__setitem__(axis, value)


BROKEN_PACKS: dict[str, tuple[Callable[[Items, str], None], list[str]]] = {
    "root zarr.json not JSON": (lambda items, s: items.update({"zarr.json": b"{not json"}), ["'zarr.json'"]),
    "root zarr.json not a group": (lambda items, s: edit_json(items, "zarr.json", lambda d: d.update(node_type="array")), ["'zarr.json'"]),
    "no root zarr.json": (lambda items, s: items.pop("zarr.json"), ["zarr.json"]),
    "root attributes missing a field": (
        lambda items, s: edit_json(items, "zarr.json", lambda d: d["attributes"].pop("sessions")),
        ["sessions"],
    ),
    "session group missing": (lambda items, s: drop(items, s + "/"), ["no group", "sessions/"]),
    "array missing": (lambda items, s: drop(items, f"{s}/radar/counter/"), ["radar/counter", "no array"]),
    "unknown dtype": (edit_meta("lidar/frames", lambda d: d.update(data_type="uint1024")), ["lidar/frames/zarr.json"]),
    "unknown codec": (edit_meta("lidar/frames", lambda d: d["codecs"].append({"name": "lzma9"})), ["lidar/frames/zarr.json"]),
    "dtype not the sensor's": (
        edit_meta("lidar/frames", lambda d: d.update(data_type="float64")),
        ["lidar/frames", "dtype float64", "uint16"],
    ),
    "frame shape not the sensor's": (edit_meta("lidar/frames", set_dim("shape", 2, 15)), ["lidar/frames", "frame shape [6, 15]"]),
    "1e12 rows": (edit_meta("radar/stamps_ns", set_dim("shape", 0, 10**12)), ["radar/stamps_ns", "125000000000 chunks"]),
    "chunks of 1e9 frames": (edit_meta("radar/frames", set_dim("chunks", 0, 10**9)), ["radar/frames", "MiB"]),
    "hash list out of step": (
        edit_meta("", lambda d: d["attributes"]["chunk_hashes"]["lidar/frames"].pop()),
        ["lidar/frames", "7 chunk hashes"],
    ),
}


@pytest.mark.parametrize("case", sorted(BROKEN_PACKS))
@pytest.mark.slow
def test_a_broken_pack_is_refused_in_one_line(made, tmp_path, case):
    change, names = BROKEN_PACKS[case]
    pack = crafted(made, tmp_path, change)
    for args in commands(pack, made["sid"], tmp_path).values():
        refused(args, [str(pack), *names])


def test_metadata_failing_its_zip_crc_is_refused_in_one_line(made, tmp_path):
    pack, data = tmp_path / "crc.zarr.zip", made["pack"].read_bytes()
    at = data.index(b'"zarr_format"')  # inside the first entry, the root zarr.json, stored uncompressed
    pack.write_bytes(data[:at] + b"'" + data[at + 1 :])
    rehash(pack)
    refused(["dataset", "info", pack], [str(pack), "'zarr.json'", "CRC"])


@pytest.mark.train
def test_train_refuses_a_broken_pack_before_training(made, tmp_path):
    pack = crafted(made, tmp_path, BROKEN_PACKS["unknown dtype"][0])
    refused(["train", pack, "--out", tmp_path / "run"], [str(pack), "lidar/frames/zarr.json"])


# HDF5 import: links and external storage refused; crafted attributes, datasets and shapes in one line.


def import_args(h5: Path, tmp_path: Path) -> list[str]:
    return ["dataset", "import", str(h5), str(tmp_path / "imported")]


def assert_nothing_left(tmp_path: Path) -> None:
    assert not (tmp_path / "imported").exists() and not list(tmp_path.glob(".imported*")), sorted(tmp_path.iterdir())


def craft_h5(made: dict[str, Any], tmp_path: Path, change: Callable[[h5py.File, h5py.Group, Path], None]) -> Path:
    h5 = tmp_path / "crafted.h5"
    h5.write_bytes(made["h5"].read_bytes())
    with h5py.File(h5, "r+") as f:
        change(f, f[f"sessions/{made['sid']}"], tmp_path)
    return h5


def external_link(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
    with h5py.File(tmp_path / "other.h5", "w") as other:
        other.create_dataset("frames", data=g["lidar/frames"][:], chunks=g["lidar/frames"].chunks)
    del g["lidar/frames"]
    g["lidar/frames"] = h5py.ExternalLink(str(tmp_path / "other.h5"), "/frames")


def soft_link(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
    f.move(g["lidar/frames"].name, "/hidden")
    g["lidar/frames"] = h5py.SoftLink("/hidden")


def external_storage(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
    data = g["radar/counter"][:]
    (tmp_path / "raw.bin").write_bytes(data.tobytes())
    del g["radar/counter"]
    g.create_dataset("radar/counter", shape=data.shape, dtype=data.dtype, external=[(str(tmp_path / "raw.bin"), 0, data.nbytes)])


def virtual(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
    data = g["radar/counter"][:]
    f.create_dataset("/hidden", data=data)
    layout = h5py.VirtualLayout(shape=data.shape, dtype=data.dtype)
    layout[:] = h5py.VirtualSource(f["/hidden"])
    del g["radar/counter"]
    g.create_virtual_dataset("radar/counter", layout)


@pytest.mark.parametrize(
    ("change", "names"),
    [
        (external_link, ["lidar/frames", "external link"]),
        (soft_link, ["lidar/frames", "soft link"]),
        (external_storage, ["radar/counter", "external"]),
        (virtual, ["radar/counter", "virtual"]),
    ],
    ids=["external-link", "soft-link", "external-storage", "virtual"],
)
def test_hdf5_import_refuses_links_and_storage_outside_the_file(made, tmp_path, change, names):
    h5 = craft_h5(made, tmp_path, change)
    refused(import_args(h5, tmp_path), [str(h5), *names])
    assert_nothing_left(tmp_path)


def set_attr(node: str, value: Any) -> Callable[[h5py.File, h5py.Group, Path], None]:
    def change(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
        (f if node == "/" else g).attrs[ROOT_ATTR if node == "/" else SESSION_ATTR] = value

    return change


def edit_session_doc(edit: Callable[[dict[str, Any]], None]) -> Callable[[h5py.File, h5py.Group, Path], None]:
    def change(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
        doc = json.loads(g.attrs[SESSION_ATTR])
        edit(doc)
        g.attrs[SESSION_ATTR] = json.dumps(doc)

    return change


def replace(key: str, make: Callable[[np.ndarray], dict[str, Any]]) -> Callable[[h5py.File, h5py.Group, Path], None]:
    def change(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
        data = g[key][:]
        del g[key]
        g.create_dataset(key, **make(data))

    return change


def remove(key: str) -> Callable[[h5py.File, h5py.Group, Path], None]:
    def change(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
        del g[key]

    return change


def flip_a_value(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
    g["lidar/frames"][40, 2, 3] ^= 1


BROKEN_H5: dict[str, tuple[Callable[[h5py.File, h5py.Group, Path], None], list[str]]] = {
    "root attribute not JSON": (set_attr("/", "{not json"), [ROOT_ATTR]),
    "root attribute a number": (set_attr("/", 5), [ROOT_ATTR]),
    "root attribute a list": (set_attr("/", "[]"), [ROOT_ATTR]),
    "session attribute not JSON": (set_attr("session", "{"), [SESSION_ATTR]),
    "session attribute missing": (lambda f, g, p: g.attrs.__delitem__(SESSION_ATTR), [SESSION_ATTR]),
    "session group missing": (lambda f, g, p: f.__delitem__(g.name), ["sessions/", "no object"]),
    "dataset missing": (remove("radar/counter"), ["radar/counter", "no object"]),
    "hash keys not the arrays": (edit_session_doc(lambda d: d["chunk_hashes"].update(frames=[])), ["chunk_hashes"]),
    "sensor info not an object": (edit_session_doc(lambda d: d["session"]["sensors"].update(lidar=5)), ["sensors"]),
    "frame shape not the sensor's": (
        replace("lidar/frames", lambda a: {"data": a[:, :, :15], "chunks": (17, 6, 15)}),
        ["lidar/frames", "frame shape [6, 15]"],
    ),
    "dtype not the sensor's": (
        replace("lidar/frames", lambda a: {"data": a.astype("float32"), "chunks": (17, 6, 16)}),
        ["lidar/frames", "dtype float32"],
    ),
    "1e12 rows": (
        replace("radar/stamps_ns", lambda a: {"shape": (10**12,), "dtype": a.dtype, "chunks": (8,)}),
        ["radar/stamps_ns", "125000000000 chunks"],
    ),
    "one chunk of 1e9 rows": (
        replace("radar/stamps_ns", lambda a: {"shape": (10**9,), "dtype": a.dtype, "chunks": (10**9 // 64,)}),
        ["radar/stamps_ns", "MiB"],
    ),
    "a value changed": (flip_a_value, ["lidar/frames", "chunk 2", "sha256"]),
}


@pytest.mark.parametrize("case", sorted(BROKEN_H5))
def test_a_broken_hdf5_file_is_refused_in_one_line_leaving_no_dataset(made, tmp_path, case):
    change, names = BROKEN_H5[case]
    h5 = craft_h5(made, tmp_path, change)
    refused(import_args(h5, tmp_path), [str(h5), *names])
    assert_nothing_left(tmp_path)


def test_an_imported_chunk_of_zeros_is_stored_so_its_pack_reads(made, tmp_path):
    """zarr skips writing a chunk equal to the fill value; a pack of the import must still hold it."""

    def zero_chunk(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
        frames = g["radar/frames"]
        frames[8:16] = 0
        doc = json.loads(g.attrs[SESSION_ATTR])
        doc["chunk_hashes"]["radar/frames"][1] = hashlib.sha256(bytes(frames[8:16].nbytes)).hexdigest()
        g.attrs[SESSION_ATTR] = json.dumps(doc)

    h5 = craft_h5(made, tmp_path, zero_chunk)
    assert runner.invoke(app, import_args(h5, tmp_path)).exit_code == 0
    pack = tmp_path / "imported.zarr.zip"
    assert runner.invoke(app, ["dataset", "pack", f"{tmp_path / 'imported'}@1.0.0", "--out", str(pack)]).exit_code == 0
    result = runner.invoke(app, ["dataset", "verify", str(pack)])
    assert result.exit_code == 0, result.output


# Issue 20 part 5: bombs that declare nothing. Memory is that of the command in a child
# process (HDF5 inflates in C, out of tracemalloc's sight), against the same command on
# the file as exported.

BOMB = 128 << 20  # what one crafted chunk inflates to, from at most 128 KB


@pytest.mark.slow
def test_hdf5_import_inflates_no_chunk_past_its_size(made, tmp_path):
    def deflated_zeros(f: h5py.File, g: h5py.Group, tmp_path: Path) -> None:
        g["lidar/frames"].id.write_direct_chunk((0, 0, 0), zlib.compress(bytes(BOMB), 9))  # the filter it declares: deflate

    h5 = craft_h5(made, tmp_path, deflated_zeros)
    assert h5.stat().st_size < made["h5"].stat().st_size + (256 << 10)
    result, peak = saeda_peak_rss(import_args(h5, tmp_path))
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert all(name in result.stderr for name in (str(h5), "lidar/frames", "chunk 0", "inflates past")), result.stderr
    assert_nothing_left(tmp_path)
    clean, baseline = saeda_peak_rss(["dataset", "import", made["h5"], tmp_path / "clean"])
    assert clean.returncode == 0, clean.stderr
    assert peak < baseline + BOMB // 4, (peak >> 20, baseline >> 20)  # before: + 128 MiB (2 MB of deflated zeros: 2.27 GB)


@pytest.mark.parametrize(
    "filters",
    [{"compression": "lzf"}, {"compression": "gzip", "shuffle": True}, {"fletcher32": True}],
    ids=["lzf", "shuffle", "fletcher32"],
)
def test_hdf5_import_refuses_filters_an_export_never_writes(made, tmp_path, filters):
    h5 = craft_h5(made, tmp_path, replace("radar/frames", lambda a: {"data": a, "chunks": (8, *a.shape[1:]), **filters}))
    refused(import_args(h5, tmp_path), [str(h5), "radar/frames", "filter"])
    assert_nothing_left(tmp_path)


def test_a_pack_of_zstd_frames_declaring_no_size_is_refused_without_inflating_them(made, tmp_path):
    """The lidar's zarr.json changed from blosc to zstd, every chunk a frame declaring nothing."""

    def zstd_bombs(items: Items, s: str) -> None:
        key = f"{s}/lidar/frames"
        edit_json(
            items,
            f"{key}/zarr.json",
            lambda d: d.update(
                codecs=[
                    c if c["name"] != "blosc" else {"name": "zstd", "configuration": {"level": 3, "checksum": False}} for c in d["codecs"]
                ]
            ),
        )
        payload = zstd_frame_without_size(BOMB)
        for name in [n for n in items if n.startswith(f"{key}/c/")]:
            items[name] = payload + struct.pack("<I", google_crc32c.value(payload))

    pack = crafted(made, tmp_path, zstd_bombs)
    result, peak = traced_peak(lambda: runner.invoke(app, ["dataset", "verify", str(pack)]))
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert f"sessions/{made['sid']}/lidar/frames chunk 0" in result.output and "declares no decoded size" in result.output, result.output
    assert peak < BOMB // 4, peak >> 20  # before: 7 KB entries inflating to 230 MB each took `dataset verify` to 7.4 GB
    refused(commands(pack, made["sid"], tmp_path)["review"], [made["sid"], "lidar/frames", "declares no decoded size"])
