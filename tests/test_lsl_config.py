"""The LSL configuration file (issue 14, item 6): a private temporary file, never a fixed name, never a followed
link."""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from kinencode.live.transport_lsl import machine_only_config


def test_each_config_is_a_new_private_file(monkeypatch):
    monkeypatch.delenv("LSLAPICFG", raising=False)
    a, b = machine_only_config(session="s1"), machine_only_config(session="s2", set_env=False)
    try:
        assert a != b and a.parent == b.parent == Path(tempfile.gettempdir())
        assert stat.S_IMODE(a.stat().st_mode) == 0o600 and a.stat().st_uid == os.getuid()
        assert "ResolveScope = machine" in a.read_text() and "SessionID = s1" in a.read_text()
        assert os.environ["LSLAPICFG"] == str(a)
    finally:
        a.unlink()
        b.unlink()


def test_the_old_fixed_name_is_not_used_nor_a_planted_link_followed(tmp_path, monkeypatch):
    # Another user could have planted /tmp/kinencode_lsl_<pid>.cfg as a symlink to a file of ours.
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    planted = Path(tempfile.gettempdir()) / f"kinencode_lsl_{os.getpid()}.cfg"
    if not planted.exists():
        planted.symlink_to(victim)
    try:
        path = machine_only_config(set_env=False)
        path.unlink()
        assert path != planted
        assert victim.read_text() == "keep me"
    finally:
        if planted.is_symlink():
            planted.unlink()
    # A path given explicitly is replaced atomically: a symlink there is replaced, its target untouched.
    link = tmp_path / "lsl_api.cfg"
    link.symlink_to(victim)
    machine_only_config(link, set_env=False)
    assert not link.is_symlink() and "ResolveScope = machine" in link.read_text()
    assert victim.read_text() == "keep me"
