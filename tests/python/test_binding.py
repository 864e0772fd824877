"""The Python package `tcs` (python/, `pip install ./python`) against the
command line: every result is compared with what the `tcs` binary writes
for the same input (the source of truth of each expected value).

Needs the package installed and the release binary (`cargo build
--release`; or set TCS_BIN). `.ci/run` does both, then `pytest tests/python`.
"""

import json
import os
import pathlib
import runpy
import shutil
import subprocess
import threading
import time

import pandas as pd
import pytest

import tcs

REPO = pathlib.Path(__file__).resolve().parents[2]
TCS = os.environ.get("TCS_BIN", str(REPO / "target" / "release" / "tcs"))
CASE1 = REPO / "campaigns" / "scenarios" / "case1_target_spin.json"

CAMPAIGN = {
    "name": "pybinding",
    "seed": 11,
    "samples": 6,
    "thrust_n": [0.5, 2],
    "sampler": "latin_hypercube",
    "base": {"duration_s": 300},
    "dispersions": {
        "deviation.target_rate_deg_s.z": {"uniform": [0.0, 2.5]},
        "deviation.rel_velocity_m_s.y": {"uniform": [-0.6, 0.2]},
        "params.j2": {"fixed": 0.0},
    },
}


def cli(*args, check=True):
    return subprocess.run([TCS, *map(str, args)], capture_output=True, text=True, check=check)


def cli_error(*args):
    """The message the CLI prints for a failing command, and its exit code."""
    o = cli(*args, check=False)
    assert o.returncode != 0, o.stdout
    errors = [l for l in o.stderr.splitlines() if l.startswith("error: ")]
    assert len(errors) == 1, o.stderr
    return errors[0][len("error: ") :], o.returncode


def read_exact(path):
    """pd.read_csv with each number parsed to the bits of its shortest
    round-trip text (pandas 3's default; pandas 2 needs round_trip)."""
    return pd.read_csv(path, **tcs._EXACT_FLOATS)


# --- simulate ---------------------------------------------------------------


def test_simulate_equals_the_cli_output(tmp_path):
    """Case 1 (3000 s): metrics equal metrics.json and the DataFrame equals
    timeseries.csv of `tcs simulate --out --sample-every 5`, bit for bit."""
    cli("simulate", CASE1, "--out", tmp_path, "--sample-every", 5)
    expected_metrics = json.loads((tmp_path / "metrics.json").read_text())
    expected_ts = read_exact(tmp_path / "timeseries.csv")
    scenario = json.loads(CASE1.read_text())
    for source in (scenario, CASE1, str(CASE1)):
        metrics, ts = tcs.simulate(source, sample_every=5)
        assert metrics == expected_metrics
        # (The CSV's whole seconds read as integers: values compared, not dtypes.)
        pd.testing.assert_frame_equal(ts, expected_ts, check_exact=True, check_dtype=False)
        assert (ts.dtypes == "float64").all()
    assert list(ts.columns) == list(tcs.TIMESERIES_COLUMNS)
    # 3000 s every 5 s, start and end included.
    assert len(ts) == 601 and ts["t_s"].iloc[-1] == 3000.0
    # Case 1's one risk, as the CLI reports it.
    assert {k for k, v in metrics["risks"].items() if v is not None} == {"attitude_loss"}


def test_numpy_values_in_a_dict_are_numbers():
    """A scenario built with numpy (np.int64 is not a Python int) runs as the
    same scenario written with plain numbers."""
    import numpy as np

    plain = {"thrust_n": 2, "duration_s": 50, "deviation": {"rel_velocity_m_s": [0.0, -0.1, 0.0]}}
    numpy = {"thrust_n": np.int64(2), "duration_s": np.float32(50), "deviation": {"rel_velocity_m_s": np.array([0.0, -0.1, 0.0])}}
    m1, ts1 = tcs.simulate(plain)
    m2, ts2 = tcs.simulate(numpy)
    assert m1 == m2
    pd.testing.assert_frame_equal(ts1, ts2, check_exact=True)


def test_sample_every_has_the_cli_bound(tmp_path):
    """The row limit of `--sample-every` (MAX_SERIES_SAMPLES rows), with the
    CLI's message (the option named as in Python)."""
    assert tcs.MAX_SERIES_SAMPLES == 1_000_000
    msg, code = cli_error("simulate", CASE1, "--out", tmp_path, "--sample-every", 0.001)
    assert code == 2
    with pytest.raises(tcs.InputError) as e:
        tcs.simulate(CASE1, sample_every=0.001)
    assert str(e.value) == msg.replace("--sample-every", "sample_every")
    assert "3.000e6 rows" in str(e.value)
    for bad in (0, -1.0, float("nan"), float("inf")):
        with pytest.raises(tcs.InputError, match="sample_every: must be a positive number of seconds"):
            tcs.simulate({"duration_s": 10}, sample_every=bad)
    # Strings and booleans are not numbers of seconds (float("1") would
    # have taken the first).
    for bad in ("1", True, None, [1.0]):
        with pytest.raises(tcs.InputError, match="sample_every: expected a number of seconds"):
            tcs.simulate({"duration_s": 10}, sample_every=bad)
    # At the limit: 1 000 000 rows are allowed (here 10 s every 1e-5 s).
    _, ts = tcs.simulate({"duration_s": 10}, sample_every=1e-5)
    assert 1_000_000 <= len(ts) <= 1_000_002


BAD_SCENARIOS = [
    # (file text, a part of the message)
    ('{"thrust_n": 2, "deviaton": {}}', "unknown field `deviaton`"),
    ('{"deviation": {"target_rate_deg_s": [0, 0, "fast"]}}', "field `deviation.target_rate_deg_s"),
    ('{"thrust_n": -1}', "thrust_n"),
    ('{"thrust_n": 2, "thrust_n": 3}', "duplicate"),
    ("[]", ""),
    ('{"duration_s": 1e400}', ""),
    ("{", ""),
]


@pytest.mark.parametrize("text,part", BAD_SCENARIOS)
def test_bad_scenarios_raise_the_cli_message(tmp_path, text, part):
    """A bad scenario file: InputError with exactly the CLI's message (file,
    line, field), where the CLI exits 2."""
    f = tmp_path / "bad.json"
    f.write_text(text)
    msg, code = cli_error("simulate", f)
    assert code == 2
    with pytest.raises(tcs.InputError) as e:
        tcs.simulate(f)
    assert str(e.value) == msg
    assert part in str(e.value)
    assert isinstance(e.value, ValueError) and isinstance(e.value, tcs.TcsError)


def test_bad_dicts_name_the_field():
    # The line and column are those of the dict as JSON, one key per line.
    with pytest.raises(tcs.InputError, match=r"^<scenario dict>:3:\d+: field `deviation.swing`: unknown field `swing`"):
        tcs.simulate({"deviation": {"swing": 1}})
    with pytest.raises(tcs.InputError, match=r"field `deviation.swing_deg`: invalid type: integer `1`, expected an array"):
        tcs.simulate({"deviation": {"swing_deg": 1}})
    with pytest.raises(tcs.InputError, match="not representable as JSON"):
        tcs.simulate({"thrust_n": float("nan")})
    with pytest.raises(tcs.InputError, match="not representable as JSON"):
        tcs.simulate({"thrust_n": object()})
    with pytest.raises(tcs.InputError, match="expected a dict or a path"):
        tcs.simulate(42)
    with pytest.raises(tcs.InputError, match="sample_every: expected a number of seconds"):
        tcs.simulate({}, sample_every="often")
    with pytest.raises(tcs.InputError, match="cannot read"):
        tcs.simulate("/nonexistent/scenario.json")


def test_hostile_files_are_input_errors(tmp_path):
    """Not UTF-8, a directory, a link: the CLI's exit-2 messages."""
    bad = tmp_path / "latin1.json"
    bad.write_bytes(b'{"name": "\xe9"}')
    link = tmp_path / "link.json"
    link.symlink_to(CASE1)
    for f in (bad, tmp_path):
        msg, code = cli_error("simulate", f)
        assert code == 2
        with pytest.raises(tcs.InputError) as e:
            tcs.simulate(f)
        assert str(e.value) == msg


def test_numerical_failure_is_a_numerical_error():
    """tests/it/cli.rs's stiff tether (exit 3): NumericalError with the time and state."""
    stiff = {
        "params": {"tether_stiffness_n_m": 5.9e11},
        "thresholds": {"rupture_load_n": 1e30},
        "tolerance": {"max_steps": 20000},
        "deviation": {"rel_velocity_m_s": [0, -0.1, 0]},
    }
    with pytest.raises(tcs.NumericalError) as e:
        tcs.simulate(stiff)
    assert str(e.value).startswith("<scenario dict>: numerical failure at t =")
    assert "state: r=[" in str(e.value)
    assert isinstance(e.value, ArithmeticError)


# --- campaigns --------------------------------------------------------------

FOLDER_FILES = ["campaign.json", "manifest.json", "risk_map.json", "runs.csv", "runs.jsonl", "summary.json"]


def test_run_campaign_writes_the_cli_folder(tmp_path):
    """The same campaign file through the CLI (1 thread) and Python (2
    threads, from the dict and from the file): the same files, byte for byte."""
    f = tmp_path / "c.json"
    f.write_text(json.dumps(CAMPAIGN))
    cli("campaign", "run", f, "--out", tmp_path / "cli", "--threads", 1, "--quiet")
    r = tcs.run_campaign(CAMPAIGN, out=tmp_path / "py", threads=2)
    r2 = tcs.run_campaign(f, out=tmp_path / "py-file")
    assert (r.in_scope, r.ran, r.already_done, r.failed, r.threads) == (12, 12, 0, 0, 2)
    assert r.out == tmp_path / "py" and r2.ran == 12
    for name in FOLDER_FILES:
        expected = (tmp_path / "cli" / name).read_bytes()
        assert (tmp_path / "py" / name).read_bytes() == expected, name
        assert (tmp_path / "py-file" / name).read_bytes() == expected, name
    assert sorted(p.name for p in (tmp_path / "py").iterdir() if not p.name.startswith(".")) == FOLDER_FILES
    assert r.risk_map == json.loads((tmp_path / "cli" / "risk_map.json").read_text())
    assert r.summary == json.loads((tmp_path / "cli" / "summary.json").read_text())
    # Resume of a complete folder makes nothing and changes nothing.
    again = tcs.run_campaign(CAMPAIGN, out=tmp_path / "py", resume=True)
    assert (again.ran, again.already_done) == (0, 12)
    assert (tmp_path / "py" / "runs.jsonl").read_bytes() == (tmp_path / "cli" / "runs.jsonl").read_bytes()


def test_report_draws_what_the_cli_draws(tmp_path):
    """tcs.report on a campaign folder writes the report.html and figures
    that `tcs report` writes on the same folder, byte for byte (the page
    names the folder in its rerun commands, so both draw the one folder);
    a folder that is no tcs output is an InputError with the CLI's exit-2
    message."""
    r = tcs.run_campaign(CAMPAIGN, out=tmp_path / "c", threads=2)
    html = tcs.report(r.out)
    assert html == r.out / "report.html"
    figs = r.out / "figures"
    py = {p.name: p.read_bytes() for p in [html, *figs.iterdir()]}
    assert any(n.endswith(".png") for n in py) and any(n.endswith(".svg") for n in py)
    html.unlink()
    shutil.rmtree(figs)
    cli("report", r.out)
    assert {p.name: p.read_bytes() for p in [html, *figs.iterdir()]} == py
    (tmp_path / "empty").mkdir()
    message, code = cli_error("report", tmp_path / "empty")
    with pytest.raises(tcs.InputError) as e:
        tcs.report(tmp_path / "empty")
    assert code == 2 and str(e.value) == message and "not a tcs output folder" in message


def test_resume_finishes_a_cut_journal(tmp_path):
    """A journal cut to its first 5 lines (and a torn sixth) finishes with
    resume=True to the same bytes as the uninterrupted run."""
    full = tcs.run_campaign(CAMPAIGN, out=tmp_path / "full", threads=1)
    lines = (tmp_path / "full" / "runs.jsonl").read_bytes().splitlines(keepends=True)
    cut = tmp_path / "cut"
    cut.mkdir()
    for name in ("campaign.json", "manifest.json"):
        (cut / name).write_bytes((tmp_path / "full" / name).read_bytes())
    (cut / "runs.jsonl").write_bytes(b"".join(lines[:5]) + lines[5][:40])
    r = tcs.run_campaign(CAMPAIGN, out=cut, resume=True)
    assert (r.already_done, r.ran) == (5, full.in_scope - 5)
    assert (cut / "runs.jsonl").read_bytes() == (tmp_path / "full" / "runs.jsonl").read_bytes()


def test_campaign_errors_carry_the_cli_message(tmp_path):
    bad = dict(CAMPAIGN, dispersions={"deviation.nope_m": {"uniform": [0, 1]}})
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(bad))
    msg, code = cli_error("campaign", "run", f, "--out", tmp_path / "cli")
    assert code == 2
    with pytest.raises(tcs.InputError) as e:
        tcs.run_campaign(f, out=tmp_path / "py")
    assert str(e.value) == msg and "deviation.nope_m" in msg
    with pytest.raises(tcs.InputError, match=r"^<campaign dict>: dispersions"):
        tcs.run_campaign(bad, out=tmp_path / "py")
    with pytest.raises(tcs.InputError, match=r"threads: must be in 1..=4096, got 0"):
        tcs.run_campaign(CAMPAIGN, out=tmp_path / "py", threads=0)
    for bad in (-1, 4097, 10**30):
        with pytest.raises(tcs.InputError, match=rf"^threads: must be in 1..=4096, got {bad}$"):
            tcs.run_campaign(CAMPAIGN, out=tmp_path / "py", threads=bad)
    with pytest.raises(tcs.InputError, match="threads: expected a whole number"):
        tcs.run_campaign(CAMPAIGN, out=tmp_path / "py", threads=1.5)
    # A folder of another campaign is refused, as by the CLI.
    tcs.run_campaign(CAMPAIGN, out=tmp_path / "one")
    other = dict(CAMPAIGN, seed=12)
    of = tmp_path / "other.json"
    of.write_text(json.dumps(other))
    msg, code = cli_error("campaign", "run", of, "--out", tmp_path / "one")
    assert code == 2
    with pytest.raises(tcs.InputError) as e:
        tcs.run_campaign(of, out=tmp_path / "one")
    assert str(e.value) == msg


FAILING = {
    "name": "pyfail",
    "seed": 3,
    "samples": 2,
    "thrust_n": [0.5],
    # tests/it/cli.rs's stiff tether, with few steps: every run fails numerically.
    "base": {
        "duration_s": 300,
        "params": {"tether_stiffness_n_m": 5.9e11},
        "thresholds": {"rupture_load_n": 1e30},
        "tolerance": {"max_steps": 2000},
        "deviation": {"rel_velocity_m_s": [0, -0.1, 0]},
    },
    "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0.0, 2.5]}},
}


def test_failed_runs_raise_unless_allowed(tmp_path):
    """The CLI exits 5 when runs failed; Python raises RunsFailedError (the
    folder written all the same, the same journal) unless allow_failures."""
    f = tmp_path / "f.json"
    f.write_text(json.dumps(FAILING))
    msg, code = cli_error("campaign", "run", f, "--out", tmp_path / "cli", "--quiet")
    assert code == 5 and msg.startswith("2 of 2 runs failed (first indices: 0, 1)")
    with pytest.raises(tcs.RunsFailedError, match=r"^2 of 2 runs failed \(first indices: 0, 1\)") as e:
        tcs.run_campaign(FAILING, out=tmp_path / "py")
    assert (e.value.result.failed, e.value.result.first_failed) == (2, (0, 1))
    assert (tmp_path / "py" / "runs.jsonl").read_bytes() == (tmp_path / "cli" / "runs.jsonl").read_bytes()
    r = tcs.run_campaign(FAILING, out=tmp_path / "py", allow_failures=True)
    assert (r.failed, r.already_done) == (2, 2)
    runs = tcs.load_campaign(r.out)
    assert list(runs["status"]) == ["numerical_failure"] * 2
    assert runs["message"].str.startswith("numerical failure at t = ").all()


def test_load_campaign_is_runs_csv(tmp_path):
    """load_campaign(dir) equals pd.read_csv(dir/runs.csv): exactly with
    round-trip parsing, and within pandas' tolerance with its default parser
    (the same under pandas 3)."""
    r = tcs.run_campaign(CAMPAIGN, out=tmp_path / "c")
    df = tcs.load_campaign(tmp_path / "c")
    pd.testing.assert_frame_equal(df, read_exact(tmp_path / "c" / "runs.csv"), check_exact=True)
    pd.testing.assert_frame_equal(df, pd.read_csv(tmp_path / "c" / "runs.csv"))
    pd.testing.assert_frame_equal(r.runs(), df)
    assert df.shape == (12, 43)
    journal = [json.loads(l) for l in (tmp_path / "c" / "runs.jsonl").read_text().splitlines()]
    assert list(df["index"]) == [rec["index"] for rec in journal] == list(range(12))
    for i, rec in enumerate(journal):
        assert df.loc[i, "deviation.target_rate_deg_s.z"] == rec["values"]["deviation.target_rate_deg_s.z"]
        assert df.loc[i, "thrust_n"] == rec["thrust_n"]
    with pytest.raises(tcs.InputError, match="not a tcs campaign output folder"):
        tcs.load_campaign(tmp_path)


def test_flags_are_booleans_and_dicts_have_the_file_limit(tmp_path):
    """resume= and allow_failures= take True or False, not "yes" (truthy, it
    would have resumed); a dict's JSON is held to the 16 MiB input limit of
    a file (a dict escaped it)."""
    for kw in ({"resume": "yes"}, {"resume": 1}, {"allow_failures": "no"}):
        with pytest.raises(tcs.InputError, match="expected True or False"):
            tcs.run_campaign(CAMPAIGN, out=tmp_path / "c", **kw)
    assert not (tmp_path / "c").exists()
    big = dict(CAMPAIGN, description="x" * (17 << 20))
    with pytest.raises(tcs.InputError, match="more than the input limit of 16777216 bytes"):
        tcs.run_campaign(big, out=tmp_path / "d")
    with pytest.raises(tcs.InputError, match="more than the input limit"):
        tcs.simulate({"description": "x" * (17 << 20)})


def test_the_gil_is_released_while_a_campaign_runs(tmp_path):
    """A Python thread keeps counting while run_campaign runs: with the GIL
    held it could not run at all during the call."""
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.005)

    t = threading.Thread(target=count)
    t.start()
    try:
        time.sleep(0.05)
        start = time.monotonic()
        tcs.run_campaign(dict(CAMPAIGN, samples=50), out=tmp_path / "c", threads=1)
        end = time.monotonic()
    finally:
        stop.set()
        t.join()
    during = [x for x in ticks if start < x < end]
    # One tick per 5 ms at best; at least a fifth of them.
    assert end - start > 0.2, "campaign too short to tell"
    assert len(during) >= (end - start) / 0.005 / 5, (len(during), end - start)


def test_keyboard_interrupt_stops_a_campaign_and_resume_finishes_it(tmp_path):
    """Ctrl-C (here _thread.interrupt_main, what SIGINT does) stops a running
    campaign as SIGINT stops the CLI: KeyboardInterrupt, the manifest counts
    the journal's runs; resume=True then finishes it to the CLI's bytes.
    The interrupt comes once the journal holds a run (no wall-clock timer:
    a loaded machine passes too), and the campaign is long enough (400 runs
    of 300 s, seconds on 1 thread; the binding looks for signals every
    50 ms) that it is stopped before its end."""
    import _thread

    big = dict(CAMPAIGN, samples=200, base={"duration_s": 300})
    journal = tmp_path / "py" / "runs.jsonl"
    stop = threading.Event()

    sent = []

    def interrupt_after_the_first_run():
        while not stop.is_set():
            if journal.exists() and journal.read_bytes().count(b"\n") >= 1:
                _thread.interrupt_main()
                sent.append(time.monotonic())
                # The main thread stops this one once it has raised; an
                # interrupt it never saw is sent again.
                stop.wait(2.0)
            else:
                time.sleep(0.01)

    watcher = threading.Thread(target=interrupt_after_the_first_run)
    raised = False
    t0 = time.monotonic()
    # A process started in the background by a shell without job control
    # inherits SIGINT ignored, and Python then installs no handler:
    # interrupt_main would do nothing. Ctrl-C's handler, for this test.
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    watcher.start()
    try:
        tcs.run_campaign(big, out=tmp_path / "py", threads=1)
    except KeyboardInterrupt:
        raised = True
    finally:
        stop.set()
        watcher.join()
        signal.signal(signal.SIGINT, previous)
    t1 = time.monotonic()
    assert raised, f"no KeyboardInterrupt in {t1 - t0:.2f} s; sent at {[round(x - t0, 3) for x in sent]}"

    manifest = json.loads((tmp_path / "py" / "manifest.json").read_text())
    lines = journal.read_text().splitlines()
    # Stopped soon after the interrupt (runs in flight finish), not at the end.
    assert not manifest["complete"] and 0 < manifest["runs_done"] == len(lines) < 400
    r = tcs.run_campaign(big, out=tmp_path / "py", resume=True)
    assert (r.already_done, r.ran) == (len(lines), 400 - len(lines))
    f = tmp_path / "big.json"
    f.write_text(json.dumps(big))
    cli("campaign", "run", f, "--out", tmp_path / "cli", "--quiet")
    for name in FOLDER_FILES:
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name


# --- the notebook-style example ----------------------------------------------


def test_quickstart_example_runs(tmp_path, monkeypatch, capsys):
    """examples/quickstart.py runs end to end; its pandas P(risk) per thrust
    level equals risk_map.json's probabilities (the engine's own count)."""
    monkeypatch.setenv("TCS_REPO", str(REPO))
    monkeypatch.setenv("TCS_QUICKSTART_OUT", str(tmp_path / "quick"))
    ns = runpy.run_path(str(REPO / "examples" / "quickstart.py"), run_name="__main__")
    p_risk = ns["p_risk"]
    rm = json.loads((tmp_path / "quick" / "risk_map.json").read_text())
    assert sorted(p_risk.index) == [0.5, 2.0, 10.0]
    for level in rm["thrust_levels"]:
        for risk, v in level["risks"].items():
            assert p_risk.loc[level["thrust_n"], risk] == pytest.approx(v["probability"], abs=1e-12), (level["thrust_n"], risk)
    assert ns["runs"].shape[0] == 72
    assert ns["metrics"]["end_reason"] == "duration"
    assert "72 runs made" in capsys.readouterr().out
