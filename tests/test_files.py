"""files.py: every output is renamed into place whole, or not at all."""

from __future__ import annotations

import json

import pytest

from atg_maniskill.files import replacing, write_json, write_text


def test_replacing_renames_onto_the_file_when_the_block_ends(tmp_path):
    path = tmp_path / "sub" / "out.npz"
    with replacing(path, ".tmp.npz") as tmp:
        assert tmp == tmp_path / "sub" / ".out.npz.tmp.npz"
        assert tmp.parent.is_dir() and not path.exists()
        tmp.write_bytes(b"new")
    assert path.read_bytes() == b"new"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.npz"]


def test_a_failed_write_leaves_the_old_file_as_it_was(tmp_path):
    path = tmp_path / "out.json"
    write_json(path, {"a": 1})
    with pytest.raises(RuntimeError), replacing(path) as tmp:
        tmp.write_text('{"a": ')  # killed mid-write
        raise RuntimeError
    assert json.loads(path.read_text()) == {"a": 1}


def test_write_text_and_write_json(tmp_path):
    write_text(tmp_path / "a.txt", "x")
    write_text(tmp_path / "a.txt", "y")
    assert (tmp_path / "a.txt").read_text() == "y"
    write_json(tmp_path / "b.json", {"k": [1, 2]})
    assert (tmp_path / "b.json").read_text() == '{\n "k": [\n  1,\n  2\n ]\n}\n'
    write_json(tmp_path / "c.json", {"k": [1, 2]}, indent=None)
    assert (tmp_path / "c.json").read_text() == '{"k": [1, 2]}\n'
