"""kinencode collect: every answer stored once, bad input refused with a 4xx and nothing stored, a token gates
everything, only the set's own files are served; readout --db reads what it stored as readout reads a CSV."""

from __future__ import annotations

import csv
import http.client
import inspect
import json
import threading
import urllib.error
import urllib.request

import pytest
from conftest import HANG_S

from kinencode.bench.collect import answer_set, post_answers
from kinencode.cli.main import collect, entrypoint
from kinencode.errors import InputError
from kinencode.stimuli.collect import MAX_BODY, Collector
from kinencode.stimuli.orders import OrderDesign, observer_order, order_seed
from kinencode.stimuli.store import AnswerStore, set_sha256


@pytest.fixture()
def served(tmp_path):
    folder = answer_set(tmp_path / "set", n_trials=6, seed=2)
    server = Collector(folder, tmp_path / "answers.sqlite")
    yield folder, server
    server.stop()


def _request(url: str, body: bytes | None = None, headers: dict | None = None) -> tuple[int, dict | str]:
    req = urllib.request.Request(url, data=body, headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(req, timeout=HANG_S) as r:
            raw, status = r.read(), r.status
    except urllib.error.HTTPError as e:
        raw, status = e.read(), e.code
    try:
        return status, json.loads(raw)
    except ValueError:
        return status, raw.decode()


def _answer(observer: str = "S01", place: int = 1, **change) -> dict:
    design = OrderDesign(6, 2, 1, 2)
    p = observer_order(design, observer)[place - 1]
    stimulus = f"T{p.trial_index:03d}_{('original', 'online')[p.version_index]}"
    return {"observer": observer, "stimulus": stimulus, "order_index": place, "order_seed": order_seed(2, observer),
            "encodes": 1, "rt": 812.5, "confidence": 3, **change}


def _count(server) -> int:
    return server.app.state.store.count()


def test_an_answer_is_stored_once_and_a_resent_one_is_a_duplicate(served):
    _, server = served
    url = server.url + "api/answers"
    a = json.dumps(_answer()).encode()
    assert _request(url, a) == (200, {"result": "stored"})
    assert _request(url, a) == (200, {"result": "duplicate"})
    status, body = _request(url, json.dumps(_answer(encodes=0)).encode())
    assert status == 409 and "first answer stays" in body["error"]
    assert _count(server) == 1
    assert _request(server.url + "api/observers/S01")[1] == {"observer": "S01", "answered": [1], "n_trials": 12}
    assert _request(server.url + "api/observers/S02")[1]["answered"] == []


@pytest.mark.parametrize("body, status, message", [
    (b"{not json", 400, "not JSON"),
    (b"\xff\xfe", 400, "not JSON"),
    (b"[1, 2]", 422, "JSON object"),
    (json.dumps(_answer(observer="S01", stimulus="T999_online")).encode(), 422, "not in the stimulus set"),
    (json.dumps(_answer(stimulus="P0_original")).encode(), 422, "practice"),
    (json.dumps({**_answer(), "observer": "../../etc"}).encode(), 422, "observer must be"),
    (json.dumps({**_answer(), "observer": "x" * 65}).encode(), 422, "observer must be"),
    (json.dumps({**_answer(), "observer": 7}).encode(), 422, "observer must be"),
    (json.dumps(_answer(order_index=2)).encode(), 422, "order_index must be 1"),
    (json.dumps(_answer(order_seed=1)).encode(), 422, "order_seed must be"),
    (json.dumps(_answer(encodes=2)).encode(), 422, "encodes"),
    (json.dumps(_answer(encodes=True)).encode(), 422, "encodes"),
    (json.dumps(_answer(rt=-5)).encode(), 422, "rt"),
    (json.dumps(_answer(rt="fast")).encode(), 422, "rt"),
    (json.dumps(_answer(confidence=9)).encode(), 422, "confidence"),
    (json.dumps({**_answer(), "pad": "x" * MAX_BODY}).encode(), 413, "over 65536 bytes"),
])
def test_bad_input_gets_a_4xx_and_stores_nothing(served, body, status, message):
    _, server = served
    got_status, got = _request(server.url + "api/answers", body)
    assert got_status == status and message in got["error"], got
    assert _count(server) == 0


def test_a_body_over_the_limit_without_a_content_length_is_refused_too(served):
    _, server = served
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=HANG_S)
    conn.putrequest("POST", "/api/answers")
    conn.putheader("Transfer-Encoding", "chunked")
    conn.putheader("Content-Type", "application/json")
    conn.endheaders()
    chunk = b"x" * 16384
    for _ in range(5):
        conn.send(f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n")
    conn.send(b"0\r\n\r\n")
    r = conn.getresponse()
    assert r.status == 413 and b"over" in r.read()
    conn.close()
    assert _count(server) == 0


def test_only_the_sets_own_files_are_served_and_nothing_sent_becomes_a_path(tmp_path):
    folder = answer_set(tmp_path / "set", n_trials=2)
    (folder / "video").mkdir()
    (folder / "video" / "T000_online.mp4").write_bytes(b"mp4")
    (folder / "secret.txt").write_text("no")
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"] = {"video/T000_online.mp4": "sha", "conditions.csv": "sha"}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    server = Collector(folder, tmp_path / "a.sqlite")
    try:
        assert urllib.request.urlopen(server.url + "video/T000_online.mp4").read() == b"mp4"
        for path in ("secret.txt", "conditions.csv", "manifest.json", "video/../secret.txt", "video/%2e%2e/secret.txt",
                     "..%2fsecret.txt", "experiment/index.html", "experiment/lib/../../secret.txt"):
            assert _request(server.url + path)[0] == 404, path
        page = urllib.request.urlopen(server.url).read().decode()
        assert "kinencode collect" in page
        js = urllib.request.urlopen(server.url + "experiment/collect.js").read().decode()
        assert js.startswith("window.KINENCODE_COLLECT = ")
    finally:
        server.stop()


def test_a_token_gates_every_request(tmp_path):
    folder = answer_set(tmp_path / "set", n_trials=6, seed=2)
    server = Collector(folder, tmp_path / "a.sqlite", token="s3cret")
    try:
        for path in ("", "api/progress", "api/observers/S01", "experiment/collect.js"):
            assert _request(server.url + path)[0] == 401, path
        assert _request(server.url + "api/answers", json.dumps(_answer()).encode())[0] == 401
        assert _request(server.url + "api/progress?token=wrong")[0] == 401
        assert _count(server) == 0
        assert _request(server.url + "api/answers", json.dumps(_answer()).encode(),
                        {"X-Kinencode-Token": "s3cret"})[0] == 200
        with urllib.request.urlopen(server.url + "api/progress?token=s3cret") as r:
            assert "kinencode_token=s3cret" in r.headers["set-cookie"]
        cookie = urllib.request.Request(server.url + "api/progress", headers={"Cookie": "kinencode_token=s3cret"})
        (row,) = json.loads(urllib.request.urlopen(cookie).read())["observers"]
        assert (row["observer"], row["answered"], row["n_trials"]) == ("S01", 1, 12)
    finally:
        server.stop()


def test_a_set_without_an_experiment_or_of_an_older_kinencode_is_refused(tmp_path):
    folder = answer_set(tmp_path / "set", n_trials=2)
    manifest = json.loads((folder / "manifest.json").read_text())
    (folder / "manifest.json").write_text(json.dumps({**manifest, "experiment": None}))
    with pytest.raises(InputError, match="no browser experiment"):
        Collector(folder, tmp_path / "a.sqlite")
    (folder / "manifest.json").write_text(json.dumps({**manifest, "counterbalancing": {"seed": 0}}))
    with pytest.raises(InputError, match="older kinencode"):
        Collector(folder, tmp_path / "a.sqlite")


def test_the_server_listens_on_127_0_0_1_unless_told():
    assert inspect.signature(collect).parameters["host"].default == "127.0.0.1"
    assert inspect.signature(Collector).parameters["host"].default == "127.0.0.1"


def test_many_observers_at_once_and_resent_answers_leave_exactly_one_row_per_answer(served):
    folder, server = served
    observers = [f"S{k:02d}" for k in range(1, 13)]
    times, errors = post_answers("127.0.0.1", server.port, folder, observers)
    again = []  # every observer resends everything, in parallel: all duplicates
    threads = [threading.Thread(target=lambda: again.append(post_answers("127.0.0.1", server.port, folder, observers)))
               for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(times) == 12 * 12
    assert all(e == [] for _, e in again)
    assert _count(server) == 12 * 12
    progress = _request(server.url + "api/progress")[1]["observers"]
    assert [(p["observer"], p["answered"]) for p in progress] == [(o, 12) for o in observers]
    page = urllib.request.urlopen(server.url).read().decode()  # the progress page, per observer
    assert all(f"<td>{o}</td><td>12 / 12</td>" in page for o in observers)


def test_readout_of_the_database_equals_readout_of_the_same_answers_in_a_csv(served, tmp_path):
    folder, server = served
    post_answers("127.0.0.1", server.port, folder, [f"S{k:02d}" for k in range(1, 7)], seed=4)
    db = server.app.state.store.path
    rows = server.app.state.store.responses()
    server.stop()
    tidy = tmp_path / "answers.csv"
    with tidy.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["observer", "stimulus", "response", "rt_ms", "confidence"])
        w.writerows((r.observer, r.stimulus, r.response, repr(r.rt_ms), int(r.confidence)) for r in rows[::-1])
    entrypoint(["readout", "--stimuli", str(folder), "--db", str(db), "--json", str(tmp_path / "db.json"),
                "--n-boot", "200"])
    entrypoint(["readout", "--stimuli", str(folder), "--responses", str(tidy), "--json", str(tmp_path / "csv.json"),
                "--n-boot", "200"])
    from_db, from_csv = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("db", "csv"))
    assert from_db == from_csv and from_db["n_responses"] == 6 * 12
    other = answer_set(tmp_path / "other", n_trials=5)
    with pytest.raises(InputError, match="another stimulus set"):
        AnswerStore(db, set_sha256(other))
    with pytest.raises(SystemExit) as e:
        entrypoint(["readout", "--stimuli", str(other), "--db", str(db)])
    assert e.value.code == 2


def test_fifty_observers_posting_eighty_answers_each_at_once_lose_nothing():
    """The benchmark's load (the server as its own process): 0 errors and all 4 000 answers stored; its speed is
    a record of `kinencode bench --only collect`, not checked here."""
    from kinencode.bench.collect import bench_collect

    rate, p99 = bench_collect(n_observers=50)
    d = rate["detail"]
    print(f"{d['stored']} of {d['expected']} stored, {d['errors']} errors; {rate['value']:.0f} answers/s, "
          f"p99 {p99['value']:.0f} ms")
    assert d["errors"] == 0 and d["stored"] == d["expected"] == 50 * 80
    assert rate["name"] == "collect.answers_per_s" and p99["name"] == "collect.answer_p99_ms"
