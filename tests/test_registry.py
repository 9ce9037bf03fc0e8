"""The method registry: one entry is all a new method needs to reach evaluate, the CLI and the app; the lookups
read the entries (corrector pools, c) instead of the names."""

from __future__ import annotations

import importlib
import socket

import numpy as np
import pytest
from conftest import HANG_S

from kinencode.alter import registry
from kinencode.alter.methods import run_offline_exact
from kinencode.alter.registry import METHODS, Method, alter, available_methods, corrector_for
from kinencode.errors import InputError
from kinencode.model.evaluate import evaluate

TOY_C = 0.5


def run_half(bundle, trial, *, method, e_des, **_):
    """The toy method: the nearest reference blended at c = 0.5, whatever problem (8) says."""
    return run_offline_exact(bundle, trial, method=method, e_des=e_des, c=TOY_C)


TOY = Method("toy_half", "offline", run_half, app_mode="toy", summary="the nearest reference at c = 0.5")


@pytest.fixture
def toy_method():
    """The registry with TOY added, and the CLI's module re-read from it; both restored after."""
    import kinencode.cli.main as cli

    METHODS[TOY.name] = TOY
    try:
        yield importlib.reload(cli)
    finally:
        del METHODS[TOY.name]
        importlib.reload(cli)


def test_a_toy_method_with_one_registry_entry_reaches_evaluate(toy_method, toy_bundle, toy_study):
    assert "toy_half" in available_methods(toy_bundle, 1)
    report = evaluate(toy_bundle, toy_study, progress=False)
    toy = report["methods"]["toy_half"]
    assert toy["n"] == report["dataset"]["n_evaluated"] > 0
    assert toy["mean_c"] == pytest.approx(TOY_C)
    # Its rates are its own: offline_exact (c from problem (8)) on the same trials differs from the fixed c.
    assert report["methods"]["offline_exact"]["mean_c"] != pytest.approx(TOY_C)


def test_a_toy_method_is_a_choice_of_the_cli_with_the_registry_rule_for_c(toy_method, capsys):
    with pytest.raises(SystemExit) as e:
        toy_method.entrypoint(["alter", "--help"])
    assert e.value.code == 0
    assert "toy_half" in capsys.readouterr().out
    # --c is refused for a method whose entry does not take c, before anything is loaded.
    with pytest.raises(SystemExit) as e:
        toy_method.entrypoint(["alter", "--method", "toy_half", "--c", "0.3"])
    assert e.value.code == 2
    assert "toy_half chooses c itself" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        toy_method.entrypoint(["alter", "--method", "no_such_method"])
    assert e.value.code == 2


def test_without_the_entry_the_cli_refuses_the_toy_name(capsys):
    from kinencode.cli import entrypoint

    with pytest.raises(SystemExit) as e:
        entrypoint(["alter", "--method", "toy_half"])
    assert e.value.code == 2 and "toy_half" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_toy_method_is_in_the_apps_mode_list_and_runs_there(toy_method, toy_bundle, toy_study):
    import viser

    from kinencode_app.gui import Tab
    from kinencode_app.session import Computations

    comp = Computations(toy_bundle, toy_study)
    tab = None
    server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        tab = Tab(server, comp, robot="panda")
        assert "toy" in tab.mode.options
        view = tab.change(mode="toy")
        assert view.settings.method == "toy_half" and view.alteration.method == "toy_half"
        expected = alter(toy_bundle, comp.trial(view.settings.trial_id), "toy_half", e_des=view.settings.e_des)
        np.testing.assert_array_equal(view.alteration.velocity, expected.velocity)
        assert f"mean c: {TOY_C:.3f}" in tab.readout.content
        assert tab.t0.disabled and tab.c.disabled  # an offline method that chooses its own c
    finally:
        if tab is not None:  # the panel drew its whole ranking: nothing is drawn after the server goes
            tab.stimuli.complete.wait(HANG_S)
        server.stop()


def test_the_corrector_pool_is_the_entrys_and_never_borrowed(toy_bundle):
    import dataclasses

    paper_only = dataclasses.replace(toy_bundle, correctors={"paper": {1: "dqn"}, "smooth": {}})
    assert corrector_for(paper_only, "online_corrector", 1) == "dqn"
    assert corrector_for(paper_only, "online", 1) is None
    with pytest.raises(InputError, match="online_smooth_corrector needs a corrector trained for e_des=1"):
        corrector_for(paper_only, "online_smooth_corrector", 1)
    assert available_methods(paper_only, 1) == tuple(n for n, m in METHODS.items()
                                                     if n != "online_smooth_corrector" and not m.trivial)
    assert set(available_methods(paper_only, 1, trivial=True)) - set(available_methods(paper_only, 1)) == {
        "reference_retimed"}
    assert "online_corrector" not in available_methods(paper_only, 0)


def test_c_is_refused_by_a_method_that_chooses_it(toy_bundle, toy_study):
    trial = toy_study.partition(1)[1][0]
    with pytest.raises(InputError, match="offline_retimed chooses c itself"):
        alter(toy_bundle, trial, "offline_retimed", c=0.3)
    with pytest.raises(InputError, match="unknown method 'nope'"):
        alter(toy_bundle, trial, "nope")
    assert alter(toy_bundle, trial, "offline_table", c=0.3).mean_c == pytest.approx(0.3)


def test_reading_the_registry_imports_no_method_module():
    """The CLI builds its choices from the registry without torch: every built-in entry names its function."""
    assert all(isinstance(m.run, str) for m in METHODS.values())
    assert all(callable(m.runner) for m in METHODS.values())
    assert registry.SCHEMES == ("paper", "smooth")
