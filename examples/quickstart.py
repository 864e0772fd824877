# %% [markdown]
# # tcs from Python: quick start
#
# A notebook in the percent format (`# %%` cells: open it in Jupyter with
# jupytext, or in VS Code, or run it as a script). Run it from the
# repository root after `pip install ./python`; `tests/python` executes it.
#
# 1. one run of a paper case, 2. the quick campaign, 3. its runs as a
# DataFrame, 4. P(risk) per thrust level with pandas.

# %%
import os
import pathlib

import pandas as pd

import tcs

REPO = pathlib.Path(os.environ.get("TCS_REPO", "."))
OUT = pathlib.Path(os.environ.get("TCS_QUICKSTART_OUT", "reports/quickstart"))

# %% [markdown]
# ## 1. A paper case: Case 1, the spinning target (3000 s)
# The scenario is a dict (here read from the repository's file; any field
# can be changed before the run). `metrics` is metrics.json, `ts` is
# timeseries.csv (units in the column names).

# %%
import json

case1 = json.loads((REPO / "campaigns/scenarios/case1_target_spin.json").read_text())
metrics, ts = tcs.simulate(case1, sample_every=10.0)
print(f"ended by {metrics['end_reason']}, distance min {metrics['distance_min_m']:.3f} m")
print("risks:", {k: v for k, v in metrics["risks"].items() if v is not None})
print(ts[["t_s", "tether_tension_n", "distance_m", "psi1_deg"]].describe().loc[["min", "max"]])

# %% [markdown]
# ## 2. The quick campaign (72 runs, 1000 s each) and 3. its runs

# %%
run = tcs.run_campaign(REPO / "campaigns/quick.json", out=OUT)
print(f"{run.ran} runs made in {run.wall_s:.1f} s on {run.threads} threads, {run.failed} failed")
runs = tcs.load_campaign(OUT)
print(runs.shape)
print(runs[["index", "thrust_n", "end_reason", "first_risk", "distance_min_m"]].head())

# %% [markdown]
# ## 4. P(risk) per thrust level
# A risk occurred in a run when its first time is set; `any` is at least one
# of the campaign's counted risks (mission-ending and hazardous by default),
# as in risk_map.json. Failed runs (status other than "ok") are left out, as
# the risk map does.

# %%
ok = runs[runs["status"] == "ok"]
risks = [c.removesuffix("_first_time_s") for c in runs.columns if c.endswith("_first_time_s")]
occurred = pd.DataFrame({r: ok[f"{r}_first_time_s"].notna() for r in risks})
occurred["any"] = occurred[run.risk_map["counted_risks"]].any(axis=1)
p_risk = occurred.groupby(ok["thrust_n"]).mean()
print(p_risk.round(3).to_string())
