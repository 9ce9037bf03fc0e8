"""File names from data: an id can never name a path outside the folder, and two ids never share a file."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from kinencode.errors import InputError
from kinencode.io.filenames import inside, safe_name, safe_names

HOSTILE = ["..", ".", "../../../pwn", "/etc/passwd", "a/b", "a\\b", "C:\\x", "nul\x00byte", ".hidden", "...",
           "-rf", "CON", "nul", "", " ", "ü" * 300, "x" * 500, "a b", "trial\n2", "%2e%2e%2f"]


def _is_plain(name: str, limit: int = 80) -> bool:
    return (bool(name) and len(name) <= limit and all(ch.isascii() and (ch.isalnum() or ch in "-_") for ch in name)
            and not name.startswith((".", "-")) and name.upper() not in {"CON", "NUL", "PRN", "AUX"})


@pytest.mark.parametrize("identifier", HOSTILE)
def test_a_hostile_id_becomes_a_plain_name_inside_the_folder(identifier, tmp_path):
    name = safe_name(identifier)
    assert _is_plain(name), name
    assert inside(tmp_path, name + ".csv").parent == tmp_path.resolve()


def test_ordinary_ids_are_kept_as_they_are():
    assert [safe_name(i) for i in ("P006_T003", "P016-T096", "trial7")] == ["P006_T003", "P016-T096", "trial7"]


@pytest.mark.parametrize("pair", [("a/b", "a_b"), ("a/b", "a\\b"), ("x" * 100, "x" * 101), ("..a", ".a"), ("ü", "u")])
def test_two_ids_that_clean_up_alike_get_different_names(pair):
    names = safe_names(pair)
    assert len(set(names.values())) == 2, names


def test_ids_that_differ_only_in_case_are_refused_rather_than_merged():
    with pytest.raises(InputError, match="same file"):
        safe_names(["Trial", "trial"])


@pytest.mark.parametrize("name", ["../x", "/tmp/x", "sub/x", ".."])
def test_inside_refuses_a_name_that_leaves_the_folder(name, tmp_path):
    with pytest.raises(InputError, match="leave the output folder"):
        inside(tmp_path, name)


@given(st.text(max_size=300))
def test_any_text_gives_a_plain_name(text):
    assert _is_plain(safe_name(text))
