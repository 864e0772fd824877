"""runs.csv and runs.parquet read with pandas (and pyarrow) as an analyst
would: numeric columns, one row per run, the same numbers as runs.jsonl.

Needs the release binary (`cargo build --release`; or set TCS_BIN).
Run: `pytest tests/python` (`.ci/run` does, after installing
tests/python/requirements.txt).
"""

import json
import os
import pathlib
import subprocess

import pandas as pd
import pyarrow.parquet as pq

REPO = pathlib.Path(__file__).resolve().parents[2]
TCS = os.environ.get("TCS_BIN", str(REPO / "target" / "release" / "tcs"))

CAMPAIGN = {
    "name": "pytables",
    "seed": 5,
    "samples": 5,
    "thrust_n": [0.5, 2],
    "base": {"duration_s": 200},
    "dispersions": {
        "deviation.target_rate_deg_s.z": {"uniform": [0.0, 2.5]},
        "deviation.rel_velocity_m_s.y": {"uniform": [-0.6, 0.2]},
        "params.j2": {"fixed": 0.0},
    },
}


def campaign(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps(CAMPAIGN))
    out = tmp_path / "out"
    subprocess.run([TCS, "campaign", "run", str(f), "--out", str(out), "--quiet"], check=True)
    subprocess.run([TCS, "campaign", "export", str(out), "--format", "parquet"], check=True)
    return out


def test_csv_and_parquet_are_numeric_tables_of_the_journal(tmp_path):
    out = campaign(tmp_path)
    journal = [json.loads(l) for l in (out / "runs.jsonl").read_text().splitlines()]
    csv = pd.read_csv(out / "runs.csv")
    par = pd.read_parquet(out / "runs.parquet")
    assert csv.shape == par.shape == (10, 43)
    assert list(csv.columns) == list(par.columns)
    text = {"status", "end_reason", "first_risk", "message"}
    for col in csv.columns:
        if col in text:
            continue
        assert csv[col].dtype.kind in "fiu", (col, csv[col].dtype)
        assert par[col].dtype.kind in "fiu", (col, par[col].dtype)
    # A dimensionless field gets `_1`; J2 switched off in every run.
    assert (csv["params.j2_1"] == 0.0).all()
    assert list(csv["index"]) == list(range(10))
    for i, rec in enumerate(journal):
        for k, v in rec["values"].items():
            col = k + "_1" if k == "params.j2" else k
            assert csv[col][i] == v and par[col][i] == v, (i, k)
        for k, v in rec["margins"].items():
            assert csv[k][i] == v and par[k][i] == v, (i, k)
        for k, v in rec["performance"].items():
            col = k + "_performance"
            assert csv[col][i] == v and par[col][i] == v, (i, k)
            if k != "any":
                # >= 0 exactly when the risk occurred.
                assert (v >= 0) == (rec["risks"][k] is not None), (i, k)
        for k, v in rec["risks"].items():
            col = k + "_first_time_s"
            if v is None:
                assert pd.isna(csv[col][i]) and pd.isna(par[col][i]), (i, k)
            else:
                assert csv[col][i] == v and par[col][i] == v, (i, k)
        assert csv["status"][i] == rec["status"] == par["status"][i]
    # Parquet types: INT64 indices, DOUBLE numbers, nullable risk times.
    schema = pq.read_schema(out / "runs.parquet")
    assert str(schema.field("index").type) == "int64" and not schema.field("index").nullable
    assert str(schema.field("distance_min_m").type) == "double"
    assert schema.field("collision_first_time_s").nullable
