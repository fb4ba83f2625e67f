"""Bounded reading and safe writing (bt_gripper/inputs.py): every check happens before the
parse, the decode or the inflate it protects, and every failure is one located InputError."""

from __future__ import annotations

import io
import json
import os
import struct
import zipfile
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from bt_gripper import inputs
from bt_gripper.errors import InputError


@pytest.fixture(autouse=True)
def default_caps():
    inputs.configure(None)
    yield
    inputs.configure(None)


def one_error(exc: pytest.ExceptionInfo[InputError]) -> str:
    (diagnostic,) = exc.value.diagnostics
    return str(diagnostic)


def test_a_file_above_its_cap_is_refused_before_it_is_read(tmp_path: Path) -> None:
    inputs.configure({"file_mib": 1})
    big = tmp_path / "big.json"
    with big.open("wb") as fh:
        fh.truncate(3 << 20)  # sparse: 3 MiB that were never written
    with pytest.raises(InputError) as exc:
        inputs.read_bytes(big, what="record")
    assert one_error(exc) == (f"{big}: error: the record is 3.0 MiB, above the cap of 1 MiB "
                              "(inputs.file_mib; raise it with --set inputs.file_mib=N)")


def test_a_device_is_read_no_further_than_the_cap() -> None:
    inputs.configure({"file_mib": 0.5})
    with pytest.raises(InputError, match=r"larger than the cap of 0\.5 MiB"):
        inputs.read_bytes("/dev/zero")


@pytest.mark.parametrize(("where", "expected"), [("folder", "it is a folder"),
                                                 ("missing", "No such file or directory")])
def test_a_folder_or_a_missing_file_is_one_line(tmp_path: Path, where: str, expected: str) -> None:
    (tmp_path / "folder").mkdir()
    with pytest.raises(InputError) as exc:
        inputs.read_text(tmp_path / where)
    assert expected in one_error(exc) and one_error(exc).startswith(str(tmp_path / where))


def test_a_fifo_without_a_writer_is_refused_without_hanging(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(inputs, "PIPE_IDLE_S", 0.2)
    os.mkfifo(tmp_path / "pipe")
    with pytest.raises(InputError, match=r"nothing wrote to the pipe for 0\.2 s"):
        inputs.read_bytes(tmp_path / "pipe")


def test_a_fifo_whose_writer_falls_silent_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(inputs, "PIPE_IDLE_S", 0.2)
    os.mkfifo(tmp_path / "pipe")
    writer = os.open(tmp_path / "pipe", os.O_RDWR)  # holds the pipe open and writes nothing
    try:
        with pytest.raises(InputError, match=r"the pipe gave nothing for 0\.2 s"):
            inputs.read_bytes(tmp_path / "pipe")
    finally:
        os.close(writer)


def test_non_utf8_is_located_at_its_byte(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    path.write_bytes(b"a,b\nok,\xff\xfe\n")
    with pytest.raises(InputError) as exc:
        inputs.read_text(path, what="table")
    assert one_error(exc) == f"{path}:2:4: error: the table is not UTF-8 text (byte 0xff)"


@pytest.mark.parametrize(("text", "depth"), [("1", 0), ("[]", 1), ('{"a": [[1], {"b": []}]}', 4),
                                             ('["[[[[", "}}}}"]', 1), ('"\\"[["', 0)])
def test_json_depth_ignores_brackets_inside_strings(text: str, depth: int) -> None:
    assert inputs.json_depth(text) == depth
    json.loads(text)


def test_deep_json_is_refused_before_parsing_and_syntax_errors_are_located(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="nests deeper than 100 levels"):
        inputs.parse_json("[" * 100_000 + "]" * 100_000, "deep.json")
    with pytest.raises(InputError) as exc:
        inputs.parse_json('{"a": 1,\n "b": }', "bad.json", "model")
    assert one_error(exc).startswith("bad.json:2:7: error: the model is not valid JSON: Expecting value")


def test_jsonl_skips_and_counts_cut_garbage_and_foreign_lines(tmp_path: Path) -> None:
    path = tmp_path / "events.jsonl"
    path.write_bytes(b'{"kind": "a"}\n\xff\n[1, 2]\n{"kind": "b"}\n' + b"[" * 500 + b"\n"
                     + b'{"kind": "c", "t')
    lines = inputs.read_jsonl(path)
    assert [e["kind"] for e in lines.items] == ["a", "b"]
    assert [n for n, _ in lines.skipped] == [2, 3, 5, 6]
    note = lines.note(path)
    assert note is not None and note.startswith(f"{path}: warning: skipped 4 unreadable line(s): line 2")


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png_header(width: int, height: int) -> bytes:
    """A small PNG file whose header claims width x height (1-bit grey) and whose pixel data
    is a few bytes: a decoder would allocate for the header's size before finding it short."""
    ihdr = struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(b"\0" * 64))
            + _chunk(b"IEND", b""))


def test_image_dimensions_come_from_the_header_before_any_decode(tmp_path: Path) -> None:
    path = tmp_path / "huge.png"
    path.write_bytes(_png_header(20000, 20000))
    assert inputs.image_size(path) == (20000, 20000)
    with pytest.raises(InputError) as exc:
        inputs.read_image(path)
    assert "is 20000x20000 px, above the cap of 25000000 px (inputs.image_pixels" in one_error(exc)


def test_tiny_truncated_and_foreign_images_are_one_line(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "thin.png"), np.zeros((1, 50, 3), np.uint8))
    with pytest.raises(InputError, match="is 50x1 px; it needs at least 3 px on each side"):
        inputs.read_image(tmp_path / "thin.png", min_side_px=3)
    (tmp_path / "cut.png").write_bytes(_png_header(64, 64))
    with pytest.raises(InputError, match="cut short or damaged"):
        inputs.read_image(tmp_path / "cut.png")
    (tmp_path / "text.png").write_text("not an image", encoding="utf-8")
    with pytest.raises(InputError, match="not an image file that can be read"):
        inputs.read_image(tmp_path / "text.png")
    ok = np.full((8, 9, 3), 7, np.uint8)
    cv2.imwrite(str(tmp_path / "ok.png"), ok)
    assert np.array_equal(inputs.read_image(tmp_path / "ok.png"), ok)


def test_an_archive_member_is_sized_from_the_directory_before_it_is_inflated(tmp_path: Path) -> None:
    inputs.configure({"array_mib": 1})
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:  # 64 MiB of zeros, ~64 KiB on disk
        buffer = io.BytesIO()
        np.lib.format.write_array(buffer, np.zeros(64 << 20, np.uint8))
        zf.writestr("table.npy", buffer.getvalue())
    assert path.stat().st_size < (1 << 20)
    with pytest.raises(InputError, match="array 'table' is 64 MiB uncompressed, above the cap of 1 MiB"):
        inputs.npz_arrays(path)


def test_archives_give_their_arrays_and_refuse_pickles_and_damage(tmp_path: Path) -> None:
    good = tmp_path / "good.npz"
    np.savez(good, a=np.arange(3), b=np.eye(2))
    arrays = inputs.npz_arrays(good, ("a",))
    assert list(arrays) == ["a"] and np.array_equal(arrays["a"], np.arange(3))
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, a=np.array([{"x": 1}], dtype=object))
    with pytest.raises(InputError, match=r"damaged or not an \.npz archive"):
        inputs.npz_arrays(pickled)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:40])
    with pytest.raises(InputError, match=r"damaged or not an \.npz archive"):
        inputs.npz_arrays(cut)


def test_a_symlink_loop_in_a_data_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "ball" / "sub").mkdir(parents=True)
    (tmp_path / "ball" / "f.png").write_bytes(b"x")
    os.symlink(tmp_path / "ball", tmp_path / "ball" / "sub" / "again")
    with pytest.raises(InputError, match="leads back into a folder already read"):
        list(inputs.real_files(tmp_path))
    os.unlink(tmp_path / "ball" / "sub" / "again")
    assert [p.name for p in inputs.real_files(tmp_path, "*.png")] == ["f.png"]


def test_printable_escapes_control_characters() -> None:
    assert inputs.printable("ball\x1b[31m\n\tok") == "ball\\x1b[31m\\n\\tok"
    assert inputs.printable("x" * 500, max_chars=10) == "x" * 9 + "…"
    assert inputs.printable("Münze 10 mm") == "Münze 10 mm"


def test_an_output_replaces_a_file_whole_or_not_at_all(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out.json"
    out.write_text("old", encoding="utf-8")
    real_replace = os.replace

    def full_disk(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(InputError) as exc:
        inputs.write_output(out, "new", "schema")
    assert one_error(exc) == f"{out}: error: cannot write the schema: No space left on device"
    assert out.read_text(encoding="utf-8") == "old" and os.listdir(tmp_path) == ["out.json"]
    monkeypatch.setattr(os, "replace", real_replace)
    inputs.write_output(out, "new", "schema")
    assert out.read_text(encoding="utf-8") == "new"


@pytest.mark.parametrize(("place", "expected"), [
    ("folder", "it is a folder"),
    ("missing/out.txt", "the folder '{tmp}/missing' does not exist"),
    ("file/out.txt", "'{tmp}/file' is not a folder"),
])
def test_a_bad_output_place_is_named_before_any_work(tmp_path: Path, place: str, expected: str) -> None:
    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("", encoding="utf-8")
    with pytest.raises(InputError) as exc:
        inputs.writable_path(tmp_path / place, "report")
    assert expected.format(tmp=tmp_path) in one_error(exc)


def test_a_full_device_is_a_located_error_and_is_not_replaced() -> None:
    with pytest.raises(InputError, match="/dev/full: error: cannot write the schema: No space left"):
        inputs.write_output("/dev/full", "x" * 10_000, "schema")
    assert Path("/dev/full").is_char_device()


@pytest.mark.parametrize(("text", "message"), [("nan", "expected a finite number, got 'nan'"),
                                               ("inf", "expected a finite number"),
                                               ("-1", "expected a number > 0, got '-1'"),
                                               ("abc", "expected a number, got 'abc'"),
                                               ("2.5", "expected an integer, got '2.5'")])
def test_a_numeric_option_refuses_nan_inf_and_out_of_range(text: str, message: str) -> None:
    import argparse

    parse = inputs.number_option(gt=0, integer=text == "2.5")
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        parse(text)
    assert inputs.number_option(gt=0)("0.5") == 0.5


def test_caps_in_the_config_are_checked_and_counts_name_their_cap() -> None:
    assert inputs.caps_problems({"rows": 0, "grid_cell": 5, "nesting": "deep"}) == [
        ("inputs.rows", "expected an integer > 0, got 0"),
        ("inputs.grid_cell", "unknown cap (did you mean 'grid_cells'?); known: "
                             + ", ".join(f.name for f in inputs.dataclasses.fields(inputs.Caps))),
        ("inputs.nesting", "expected an integer > 0, got 'deep'"),
    ]
    inputs.configure({"grid_cells": 10})
    with pytest.raises(InputError) as exc:
        inputs.check_count(11, "grid_cells", "cells of the grid", "--grid")
    assert one_error(exc) == ("--grid: error: cells of the grid: 11 is above the cap of 10 "
                              "(inputs.grid_cells; raise it with --set inputs.grid_cells=N)")
