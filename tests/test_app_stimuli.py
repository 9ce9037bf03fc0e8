"""The app's Stimuli panel without a browser: its table is the library's ranking for the chosen sort, marked
trials are exported (the same folder as ``kinencode stimuli``) into a fresh server-named sub-folder of the output
folder only, zipped there and offered as one download."""

from __future__ import annotations

import csv
import json
import socket
import zipfile

import pytest
from conftest import HANG_S

from kinencode.defaults import load_bundle, load_study
from kinencode.stimuli import STIMULUS_KIND, rank_trials


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from kinencode_app.server import App

    out = tmp_path_factory.mktemp("exports")
    app = App(load_bundle(None), load_study(None), robot="panda", port=_free_port(), out_dir=out)
    yield app
    app.stop()


def test_the_panel_shows_the_library_ranking_for_the_chosen_sort(app):
    tab = app.open_tab(app.server, key=-1)
    panel = tab.stimuli
    assert panel.shown.wait(HANG_S)  # the first method's rows, which the App's background ranking told the panel
    shown = {r.method for r in panel.rows}
    assert panel.complete.wait(HANG_S)  # then every method's
    assert shown <= {r.method for r in panel.rows}
    comp = app.computations
    for label, key in (("closeness", "closeness"), ("c", "c"), ("final distance", "final_distance")):
        panel.sort.value = label  # as the dropdown would
        expected = rank_trials(comp.bundle, comp.study, e_des=1, sort_by=key)
        assert [r.as_dict() for r in panel.rows] == [r.as_dict() for r in expected]
        text = panel.table.content
        assert "| trial | method | ε̂ before→after | c | final mm | plausible |" in text
        first = expected[0]
        assert (f"| `{first.trial}` | {first.method} | {first.eps_before:.2f}→{first.eps_after:.2f} | "
                f"{first.c:.2f} |") in text
    panel.plausible.value = True
    assert panel.rows == rank_trials(comp.bundle, comp.study, e_des=1, sort_by="final_distance", plausible_only=True)
    assert all(r.plausible for r in panel.rows)
    panel.plausible.value = False


def test_marked_trials_are_exported_inside_the_output_folder_and_offered_as_a_zip(app, monkeypatch):
    tab = app.open_tab(app.server, key=-2)
    panel = tab.stimuli
    sent = []
    monkeypatch.setattr(app.server, "send_file_download",
                        lambda name, content, **kw: sent.append((name, content)), raising=False)
    ids = [t.id for t in app.computations.study if t.label == 0][:2]
    for trial_id in ids:  # mark the tab's current trial, as the button would
        tab.change(trial_id=trial_id)
        panel.mark()
    assert panel.marked == ids and all(f"`{t}`" in panel.marked_md.content for t in ids)
    tab.change(trial_id=ids[0])
    panel.unmark()
    panel.mark()
    assert sorted(panel.marked) == sorted(ids)

    before = set(app.out_dir.iterdir())
    panel.video.value = "none"  # no video rendering in the test
    folder = panel.export()
    out = app.out_dir
    assert folder.parent == out and folder.name.startswith("study_") and folder.is_dir()
    new = set(out.iterdir()) - before
    assert new == {folder, out / f"{folder.name}.zip"}  # nothing else, nothing outside
    with (folder / "conditions.csv").open(newline="") as fh:
        trials = {row["trial"] for row in csv.DictReader(fh)}
    assert trials == set(ids)
    assert json.loads((folder / "manifest.json").read_text())["kind"] == STIMULUS_KIND
    assert [name for name, _ in sent] == [f"{folder.name}.zip"]
    content = sent[0][1]
    assert content == (out / f"{folder.name}.zip").read_bytes()
    with zipfile.ZipFile(out / f"{folder.name}.zip") as z:
        names = z.namelist()
    assert f"{folder.name}/conditions.csv" in names and all(n.startswith(f"{folder.name}/") for n in names)
    assert "Downloaded" in panel.export_note.content
