#!/usr/bin/env python3
"""Writes the hostile-input corpus: tests/hostile/inputs/* and cases.tsv.

Each case: an input file, the command (`{file}` = the input, `{out}` = a
fresh output folder), the expected exit code and a fragment of the message.
Run from the repository root; tests/it/hostile.rs runs the cases.
"""
import json, os

ROOT = os.path.dirname(os.path.abspath(__file__))
INP = os.path.join(ROOT, "inputs")
cases = []
# Every input is written anew: no file of an earlier numbering stays.
for old in os.listdir(INP):
    if old.endswith(".json"):
        os.remove(os.path.join(INP, old))

def case(name, text, cmd, code, frag):
    fn = f"{len(cases):03d}-{name}.json"
    with open(os.path.join(INP, fn), "w", encoding="utf-8", newline="") as f:
        f.write(text)
    assert "\t" not in frag and "\n" not in frag
    cases.append((fn, cmd, code, frag))

SIM = "simulate {file}"
RUN = "campaign run {file} --out {out} --quiet"
ENV = "envelope {file} --out {out} --quiet"
SLURM = "campaign slurm {file} --shards 2 --out {out}"

# ---------------------------------------------------------------- scenario syntax
for name, text, frag in [
    ("empty", "", "EOF while parsing"),
    ("open-brace", "{", "EOF while parsing"),
    ("trailing-text", "{} x", "trailing content"),
    ("trailing-doc", "{}{}", "trailing content"),
    ("top-array", "[]", "positional form"),
    ("top-array-values", "[null, null, 0.5]", "positional form"),
    ("top-null", "null", "invalid type: null"),
    ("top-number", "42", "invalid type: integer"),
    ("top-string", "\"x\"", "invalid type: string"),
    ("nan-literal", "{\"thrust_n\": NaN}", "expected value"),
    ("inf-literal", "{\"thrust_n\": Infinity}", "expected value"),
    ("huge-number", "{\"thrust_n\": 1e999}", "number out of range"),
    ("dup-key", "{\"thrust_n\": 1, \"thrust_n\": 2}", "duplicate key `thrust_n`"),
    ("dup-nested", "{\"params\": {\"node_mass_kg\": 1, \"node_mass_kg\": 2}}", "duplicate key `node_mass_kg`"),
    ("unknown-field", "{\"thrust\": 1}", "unknown field `thrust`"),
    ("unknown-nested", "{\"params\": {\"node_mass\": 1}}", "unknown field `node_mass`"),
    ("params-array", "{\"params\": []}", "field `params`"),
    ("deviation-array", "{\"deviation\": []}", "field `deviation`"),
    ("thresholds-array", "{\"thresholds\": []}", "field `thresholds`"),
    ("tolerance-array", "{\"tolerance\": []}", "field `tolerance`"),
    ("vector-short", "{\"deviation\": {\"target_rate_deg_s\": [1, 2]}}", "deviation.target_rate_deg_s"),
    ("vector-long", "{\"deviation\": {\"target_rate_deg_s\": [1, 2, 3, 4]}}", "deviation.target_rate_deg_s"),
    ("vector-object", "{\"deviation\": {\"target_rate_deg_s\": {\"x\": 1}}}", "deviation.target_rate_deg_s"),
    ("thrust-string", "{\"thrust_n\": \"1\"}", "field `thrust_n`"),
    ("thrust-null", "{\"thrust_n\": null}", "field `thrust_n`"),
    ("thrust-negative", "{\"thrust_n\": -1}", "thrust_n"),
    ("end-unknown", "{\"end\": \"never\"}", "field `end`"),
    ("method-unknown", "{\"tolerance\": {\"method\": \"euler\"}}", "tolerance.method"),
    ("max-steps-negative", "{\"tolerance\": {\"max_steps\": -1}}", "tolerance.max_steps"),
    ("max-steps-float", "{\"tolerance\": {\"max_steps\": 1.5}}", "tolerance.max_steps"),
    ("max-steps-zero", "{\"tolerance\": {\"max_steps\": 0}}", "tolerance.max_steps"),
    ("rtol-atol-zero", "{\"tolerance\": {\"rtol\": 0, \"atol\": 0}}", "tolerance"),
    ("gravity-number", "{\"params\": {\"gravity_gradient_torque\": 1}}", "params.gravity_gradient_torque"),
    ("name-number", "{\"name\": 5}", "field `name`"),
    ("bom", "\ufeff{}", "expected value"),
    ("comment", "// hi\n{}", "expected value"),
    ("single-quotes", "{'thrust_n': 1}", "key must be a string"),
    ("deep-nesting", "[" * 200 + "]" * 200, "recursion limit"),
]:
    case("scenario-" + name, text, SIM, 2, frag)

for field, kind in [
    ("a0_m", "positive"), ("earth_radius_m", "positive"), ("g_e_m_s2", "positive"), ("isp_s", "positive"),
    ("tug_mass_kg", "positive"), ("target_mass_kg", "positive"), ("tether_length_m", "positive"),
    ("tether_diameter_m", "positive"), ("tether_youngs_modulus_pa", "positive"), ("tether_stiffness_n_m", "positive"),
    ("tether_tensile_strength_pa", "positive"), ("bridle_length_m", "positive"), ("bridle_stiffness_n_m", "positive"),
    ("node_mass_kg", "positive"), ("graveyard_raise_m", "nonneg"), ("mu_m3_s2", "nonneg"),
    ("tether_damping_n_s_m", "nonneg"), ("bridle_damping_n_s_m", "nonneg"),
]:
    case("params-" + field, json.dumps({"params": {field: -1}}), SIM, 2, "params." + field)
for field in ["slack_margin_m", "intertwist_deg", "attitude_loss_deg", "spin_deg", "rupture_load_n"]:
    case("thresholds-" + field, json.dumps({"thresholds": {field: -1}}), SIM, 2, "thresholds." + field)
case("thresholds-collision", json.dumps({"thresholds": {"collision_distance_m": -1}}), SIM, 2,
     "thresholds.collision_distance_m")
for field in ["rtol", "atol", "initial_step_s", "max_step_s", "node_error_weight"]:
    case("tolerance-" + field, json.dumps({"tolerance": {field: -1}}), SIM, 2, "tolerance." + field)
case("inertia-zero", json.dumps({"params": {"tug_inertia_kg_m2": [0, 1, 1]}}), SIM, 2, "params.tug_inertia_kg_m2[0]")
case("bridle-too-far", json.dumps({"params": {"bridle_length_m": 0.1}}), SIM, 2, "params.bridle_points_m")
case("sample-every-tiny", json.dumps({"duration_s": 600}), SIM + " --out {out} --sample-every 1e-5", 2,
     "--sample-every")
case("sample-every-zero", "{}", SIM + " --out {out} --sample-every 0", 2, "--sample-every")
case("sample-every-negative", "{}", SIM + " --out {out} --sample-every=-1", 2, "--sample-every")

# ---------------------------------------------------------------- campaign
def camp(**kw):
    c = {"name": "h", "seed": 1, "samples": 4, "thrust_n": [0.5], "base": {"duration_s": 5},
         "dispersions": {"deviation.target_rate_deg_s.z": {"uniform": [0, 1]}}}
    for k, v in kw.items():
        if v is None:
            c.pop(k, None)
        else:
            c[k] = v
    return json.dumps(c)

for name, value in [("dotdot", "../../x"), ("absolute", "/tmp/x"), ("slash", "a/b"), ("empty", ""), ("dot", "."),
                    ("dotdot-only", ".."), ("newline", "x\necho PWNED; #"), ("space", "my campaign"),
                    ("unicode", "café"), ("too-long", "x" * 200), ("backslash", "a\\b"), ("semicolon", "a;b"),
                    ("dollar", "$(id)"), ("nul", "a\u0000b")]:
    case("campaign-name-" + name, camp(name=value), RUN, 2, "name: `")
    if name in ("newline", "dollar", "semicolon"):
        case("slurm-name-" + name, camp(name=value), SLURM, 2, "name: `")
for name, kw, frag in [
    ("samples-zero", dict(samples=0), "samples: must be > 0"),
    ("samples-missing", dict(samples=None), "samples: must be > 0"),
    ("samples-negative", dict(samples=-1), "field `samples`"),
    ("samples-float", dict(samples=1.5), "field `samples`"),
    ("samples-2e63", dict(samples=2**63, thrust_n=[0.5, 1]), "exceeds the limit of 10000000 runs"),
    ("samples-u64max", dict(samples=2**64 - 1, thrust_n=[0.5, 1]), "exceeds the limit"),
    ("samples-overflow-u64", dict(samples=2**64), "field `samples`"),
    ("samples-1e12", dict(samples=10**12), "exceeds the limit of 10000000 runs"),
    ("samples-string", dict(samples="10"), "field `samples`"),
    ("thrust-empty", dict(thrust_n=[]), "thrust_n: needs at least one"),
    ("thrust-negative", dict(thrust_n=[-1]), "thrust_n[0]"),
    ("thrust-many", dict(thrust_n=[0.5] * 1001), "at most 1000 thrust levels"),
    ("thrust-object", dict(thrust_n={"a": 1}), "field `thrust_n`"),
    ("seed-negative", dict(seed=-1), "field `seed`"),
    ("seed-missing", dict(seed=None), "missing field `seed`"),
    ("name-missing", dict(name=None), "missing field `name`"),
    ("sampler-unknown", dict(sampler="halton"), "field `sampler`"),
    ("base-array", dict(base=[]), "field `base`"),
    ("base-params-array", dict(base={"params": []}), "field `base.params`"),
    ("base-invalid", dict(base={"params": {"node_mass_kg": -1}}), "base.params.node_mass_kg"),
    ("thresholds-wrong-type", dict(thresholds={"collision_distance_m": "far"}), "thresholds.collision_distance_m"),
    ("thresholds-unknown", dict(thresholds={"collision_m": 3}), "collision_m"),
    ("thresholds-negative", dict(thresholds={"spin_deg": -1}), "base.thresholds.spin_deg"),
    ("stop-string", dict(stop_at_first_risk="yes"), "field `stop_at_first_risk`"),
    ("unknown-top", dict(samplr="sobol"), "unknown field `samplr`"),
    ("dispersions-array", dict(dispersions=[]), "field `dispersions`"),
]:
    case("campaign-" + name, camp(**kw), RUN, 2, frag)

Z = "deviation.target_rate_deg_s.z"
Y = "deviation.rel_velocity_m_s.y"
for name, dist, frag in [
    ("uniform-reversed", {"uniform": [1, 0]}, "needs lo < hi"),
    ("uniform-equal", {"uniform": [1, 1]}, "needs lo < hi"),
    ("uniform-huge", {"uniform": [-1e308, 1e308]}, "is not finite"),
    ("uniform-one", {"uniform": [0]}, "field `dispersions." + Z),
    ("uniform-three", {"uniform": [0, 1, 2]}, "field `dispersions." + Z),
    ("uniform-object", {"uniform": {"lo": 0}}, "field `dispersions." + Z),
    ("normal-std-zero", {"normal": {"mean": 0, "std": 0}}, "normal.std"),
    ("normal-std-negative", {"normal": {"mean": 0, "std": -1}}, "normal.std"),
    ("normal-std-huge", {"normal": {"mean": 0, "std": 1e308}}, "mean ± 10·std must be finite"),
    ("normal-mean-huge", {"normal": {"mean": 1.7e308, "std": 1e307}}, "mean ± 10·std must be finite"),
    ("normal-truncate-reversed", {"normal": {"mean": 0, "std": 1, "truncate": [1, 0]}}, "normal.truncate"),
    ("normal-missing-std", {"normal": {"mean": 0}}, "missing field `std`"),
    ("normal-array", {"normal": [0, 1]}, "positional form"),
    ("normal-unknown", {"normal": {"mean": 0, "std": 1, "skew": 1}}, "unknown field `skew`"),
    ("log-uniform-zero", {"log_uniform": [0, 1]}, "log_uniform"),
    ("log-uniform-negative", {"log_uniform": [-1, 1]}, "log_uniform"),
    ("grid-empty", {"grid": []}, "needs at least one value"),
    ("grid-string", {"grid": ["a"]}, "field `dispersions." + Z),
    ("fixed-string", {"fixed": "x"}, "field `dispersions." + Z),
    ("unknown-dist", {"beta": [1, 2]}, "unknown variant `beta`"),
    ("two-dists", {"uniform": [0, 1], "fixed": 1}, "field `dispersions." + Z),
    ("dist-null", None, "field `dispersions." + Z),
]:
    case("dist-" + name, camp(dispersions={Z: dist}), RUN, 2, frag)
for name, path in [("unknown", "deviation.nope"), ("thrust", "thrust_n"), ("tolerance", "tolerance.rtol"),
                   ("empty", ""), ("prefix", "deviation")]:
    case("path-" + name, camp(dispersions={path: {"uniform": [0, 1]}}), RUN, 2, "unknown field path")
case("dist-duplicate-path",
     '{"name": "h", "seed": 1, "samples": 4, "thrust_n": [0.5], "dispersions": {"%s": {"uniform": [0, 1]}, "%s": {"uniform": [0, 2]}}}' % (Z, Z),
     RUN, 2, "duplicate key `%s`" % Z)
case("campaign-dup-top", '{"name": "h", "name": "g", "seed": 1, "samples": 4, "thrust_n": [0.5]}', RUN, 2,
     "duplicate key `name`")
case("campaign-trailing", camp() + "\n]", RUN, 2, "trailing content")
case("campaign-top-array", "[\"h\", 1, 4, [0.5]]", RUN, 2, "field `[1]`")
case("campaign-top-array-typed", "[\"h\", null, 1, 4, [0.5]]", RUN, 2, "positional form")
grid10 = {f"params.bridle_points_m.{j}.{c}": {"grid": [float(i) / 1000 for i in range(100)]}
          for j in range(4) for c in "xyz"}
grid10 = dict(list(grid10.items())[:10])
case("grid-product-overflow", camp(samples=None, sampler="grid", dispersions=grid10), RUN, 2,
     "exceeds the limit of 10000000 points")
case("grid-sampler-uniform", camp(samples=None, sampler="grid"), RUN, 2, "needs `grid` or `fixed`")
case("grid-samples-mismatch", camp(samples=3, sampler="grid", dispersions={Z: {"grid": [0, 1]}}), RUN, 2,
     "does not match the grid")
case("grid-too-many-values", camp(samples=None, sampler="grid", dispersions={Z: {"grid": [0.0] * 100001}}), RUN, 2,
     "at most 100000 values")
sob = {f"params.bridle_points_m.{j}.{c}": {"uniform": [0, 0.001]} for j in range(4) for c in "xyz"}
sob.update({f"deviation.{f}.{c}": {"uniform": [0, 0.001]} for f in ["target_rate_deg_s", "tug_rate_deg_s"] for c in "xyz"})
sob.update({f"deviation.target_euler_deg.{c}": {"uniform": [0, 0.001]} for c in "xyz"})
sob["deviation.tug_euler_deg.x"] = {"uniform": [0, 0.001]}
case("sobol-too-many-dims", camp(sampler="sobol", dispersions=sob), RUN, 2, "sobol supports at most 21")
for name, rm, frag in [
    ("three-axes", [{"field": Z, "bins": 2}] * 3, "at most two axes"),
    ("not-dispersed", [{"field": Y, "bins": 2}], "not a dispersed"),
    ("both", [{"field": Z, "bins": 2, "edges": [0, 1]}], "give exactly one"),
    ("neither", [{"field": Z}], "give exactly one"),
    ("bins-zero", [{"field": Z, "bins": 0}], "bins: must be > 0"),
    ("bins-1e9", [{"field": Z, "bins": 10**9}], "at most 10000 bins"),
    ("bins-negative", [{"field": Z, "bins": -1}], "field `risk_map[0].bins`"),
    ("edges-one", [{"field": Z, "edges": [1]}], "strictly increasing"),
    ("edges-reversed", [{"field": Z, "edges": [1, 0]}], "strictly increasing"),
    ("edges-equal", [{"field": Z, "edges": [0, 0]}], "strictly increasing"),
    ("edges-many", [{"field": Z, "edges": list(range(20000))}], "at most 10001 edges"),
    ("cells-too-many", [{"field": Z, "bins": 10000}, {"field": Y, "bins": 1000}], "exceed the limit of 200000"),
    ("object", {"field": Z, "bins": 2}, "field `risk_map`"),
    ("axis-array", [[Z, None, 2]], "positional form"),
]:
    d = {Z: {"uniform": [0, 1]}, Y: {"uniform": [0, 1]}} if name == "cells-too-many" else {Z: {"uniform": [0, 1]}}
    case("riskmap-" + name, camp(dispersions=d, risk_map=rm), RUN, 2, frag)
case("riskmap-tiny-range", camp(dispersions={Z: {"uniform": [0, 1e-320]}}, risk_map=[{"field": Z, "bins": 10000}]),
     RUN, 2, "not finite, strictly increasing edges")
# Finite but absurd draws: every run fails numerically, and says so (exit 5).
case("riskmap-normal-huge-bins",
     camp(dispersions={Z: {"normal": {"mean": 0, "std": 1e306}}}, risk_map=[{"field": Z, "bins": 3}]), RUN, 5,
     "4 of 4 runs failed (first indices: 0, 1, 2, 3)")
case("campaign-threads-zero", camp(), RUN + " --threads 0", 2, "--threads")
case("campaign-threads-huge", camp(), RUN + " --threads 1000000", 2, "--threads: must be in 1..=4096")
for s, frag in [("0/4", "--shard"), ("5/4", "--shard"), ("x", "--shard"), ("1/0", "--shard"), ("1-4", "--shard")]:
    case("campaign-shard-" + s.replace("/", "-of-"), camp(), RUN + " --shard " + s, 2, frag)
case("slurm-shards-zero", camp(), "campaign slurm {file} --shards 0 --out {out}", 2, "--shards")
case("slurm-shards-too-many", camp(), "campaign slurm {file} --shards 5 --out {out}", 2, "--shards")
case("slurm-partition-injection", camp(), "campaign slurm {file} --shards 2 --out {out} --partition a;id", 2,
     "--partition")
case("slurm-time-space", camp(), "campaign slurm {file} --shards 2 --out {out} --time 1:00;id", 2, "--time")

# ---------------------------------------------------------------- envelope
def env(**kw):
    e = {"name": "e", "thrust_n": [0.5], "base": {"duration_s": 5},
         "axes": [{"name": "v", "field": Y, "unit": "m/s", "range": [0, 7], "tolerance": 0.1}]}
    for k, v in kw.items():
        if v is None:
            e.pop(k, None)
        else:
            e[k] = v
    return json.dumps(e)

def axis(**kw):
    a = {"name": "v", "field": Y, "unit": "m/s", "range": [0, 7], "tolerance": 0.1}
    a.update(kw)
    return [a]

for name, value in [("dotdot", "../x"), ("absolute", "/etc/x"), ("newline", "a\nb"), ("empty", "")]:
    case("envelope-name-" + name, env(name=value), ENV, 2, "name: `")
for name, kw, frag in [
    ("thrust-empty", dict(thrust_n=[]), "thrust_n"),
    ("thrust-many", dict(thrust_n=[0.5] * 1001), "at most 1000 thrust levels"),
    ("risks-unknown", dict(risks=["meteor"]), "unknown risk `meteor`"),
    ("risks-empty", dict(risks=[]), "needs at least one risk"),
    ("tolerance-1e-16", dict(axes=axis(tolerance=1e-16)), "below the floating-point resolution"),
    ("tolerance-zero", dict(axes=axis(tolerance=0)), "axes[0].tolerance"),
    ("tolerance-negative", dict(axes=axis(tolerance=-1)), "axes[0].tolerance"),
    ("scan-1", dict(axes=axis(scan_points=1)), "axes[0].scan_points"),
    ("scan-1e12", dict(axes=axis(scan_points=10**12)), "axes[0].scan_points"),
    ("scan-negative", dict(axes=axis(scan_points=-1)), "field `axes[0].scan_points`"),
    ("range-reversed", dict(axes=axis(range=[7, 0])), "axes[0].range"),
    ("range-negative", dict(axes=axis(range=[-1, 1])), "axes[0].range"),
    ("range-huge", dict(axes=axis(range=[0, 1e308], tolerance=1e300)), "axes[0].range"),
    ("direction-2", dict(axes=axis(direction=2)), "axes[0].direction"),
    ("field-unknown", dict(axes=axis(field="deviation.nope")), "unknown field path"),
    ("axis-risks-unknown", dict(axes=axis(risks=["x"])), "unknown risk"),
    ("axes-object", dict(axes={"name": "v"}), "field `axes`"),
    ("axis-positional", dict(axes=[["v", Y, "m/s", 1, [0, 7], 11, 0.1]]), "positional form"),
    ("unknown-field", dict(axis=[]), "unknown field `axis`"),
]:
    case("envelope-" + name, env(**kw), ENV, 2, frag)
case("envelope-threads-huge", env(), ENV + " --threads 99999999", 2, "--threads: must be in 1..=4096")
def plane(**kw):
    p = {"name": "p", "x": axis()[0], "y": dict(axis()[0], field=Z, name="w"), "tolerance": 0.01}
    p.update(kw)
    return [p]
for name, kw, frag in [
    ("rays-1", dict(rays=1), "planes[0].rays"),
    ("rays-1e12", dict(rays=10**12), "planes[0].rays"),
    ("scan-1e12", dict(scan_points=10**12), "planes[0].scan_points"),
    ("tolerance-zero", dict(tolerance=0), "planes[0].tolerance"),
    ("tolerance-one", dict(tolerance=1), "planes[0].tolerance"),
    ("tolerance-1e-300", dict(tolerance=1e-300), "planes[0].tolerance"),
]:
    case("plane-" + name, env(axes=[], planes=plane(**kw)), ENV, 2, frag)
pc = {"name": "p", "seed": 1, "samples": 2, "thrust_n": [0.5], "base": {"duration_s": 5},
      "dispersions": {Z: {"uniform": [0, 1]}}, "risk_map": [{"field": Z, "bins": 2}]}
for name, pr, frag in [
    ("scales-zero-riskmap", {"campaign": pc, "scales": [0, 1], "target": 0.1}, "probabilistic.scales[0]"),
    ("scales-empty", {"campaign": pc, "scales": [], "target": 0.1}, "probabilistic.scales"),
    ("scales-negative", {"campaign": pc, "scales": [-1], "target": 0.1}, "probabilistic.scales"),
    ("scales-many", {"campaign": pc, "scales": [1.0] * 1001, "target": 0.1}, "at most 1000 scales"),
    ("target-zero", {"campaign": pc, "scales": [1], "target": 0}, "probabilistic.target"),
    ("target-one", {"campaign": pc, "scales": [1], "target": 1}, "probabilistic.target"),
    ("campaign-invalid", {"campaign": dict(pc, samples=0), "scales": [1], "target": 0.1},
     "probabilistic.campaign.samples"),
    ("campaign-name", {"campaign": dict(pc, name="../x"), "scales": [1], "target": 0.1},
     "probabilistic.campaign.name"),
    ("scale-overflow", {"campaign": pc, "scales": [1e308], "target": 0.1}, "probabilistic.scales[0]"),
    ("runs-over-limit", {"campaign": dict(pc, samples=5000000, thrust_n=[0.5]), "scales": [1, 2, 3], "target": 0.1},
     "exceed the limit of 10000000"),
]:
    case("prob-" + name, env(axes=[], probabilistic=pr), ENV, 2, frag)

# ---------------------------------------------------------------- other flags
case("regress-alpha-zero", "{}", "regress --baseline {out} --current {out} --alpha 0", 2, "--alpha")
case("regress-alpha-big", "{}", "regress --baseline {out} --current {out} --alpha 2", 2, "--alpha")
case("regress-not-output", "{}", "regress --baseline {out} --current {out}", 2, "not a tcs campaign output folder")
case("report-not-output", "{}", "report {out}", 2, "not a tcs output folder")
case("bench-rtol-negative", "{}", "bench --quick --rtol=-1", 2, "--rtol")
case("bench-method-unknown", "{}", "bench --quick --method euler", 2, "--method")
case("merge-not-output", "{}", "campaign merge {out} --out {out}/m", 2, "not a campaign output folder")
case("rerun-not-output", "{}", "campaign rerun {out} --index 0", 2, "campaign.json: missing")
case("rerun-index-negative", "{}", "campaign rerun {out} --index -1", 2, "unexpected argument '-1'")
case("rerun-index-huge", "{}", "campaign rerun {out} --index 18446744073709551616", 2, "--index")
case("export-not-output", "{}", "campaign export {out} --format parquet", 2, "campaign.json: missing")
case("export-format-unknown", "{}", "campaign export {out} --format xlsx", 2, "invalid value 'xlsx'")

# ---------------------------------------------------------------- found by the hostile-input hunt of 2026-12-18
# A risk map's cells are held once per thrust level: 1e4 cells × 30 levels
# (1e6 cells × 20 levels had taken 4.7 GB and aborted).
case("riskmap-cells-times-levels",
     camp(thrust_n=[0.5 + k for k in range(30)], dispersions={Z: {"uniform": [0, 1]}, Y: {"uniform": [0, 1]}},
          risk_map=[{"field": Z, "bins": 100}, {"field": Y, "bins": 100}]),
     RUN, 2, "× 30 thrust levels and variants = 300000 exceed the limit of 200000 cells in all")
# Runs certain to fail after hours: more steps needed than allowed.
case("scenario-max-step-certain-failure", json.dumps({"duration_s": 3000, "tolerance": {"max_step_s": 1e-9}}), SIM, 2,
     "need at least 3.000e12 steps, more than tolerance.max_steps")
case("scenario-max-steps-huge", json.dumps({"tolerance": {"max_steps": 18446744073709551615}}), SIM, 2,
     "tolerance.max_steps: must be 1 to 1000000000")
case("campaign-max-step-certain-failure", camp(base={"duration_s": 3000, "tolerance": {"max_step_s": 1e-9}}), RUN, 2,
     "more than tolerance.max_steps")
case("variant-max-step-certain-failure",
     camp(variants=[{"name": "a", "overrides": {}}, {"name": "b", "overrides": {"tolerance.max_step_s": 1e-9}}],
          base={"duration_s": 3000}),
     RUN, 2, "more than tolerance.max_steps")
# An envelope's coarse scans alone: 1000 levels × 10000 rays × 10000 points.
case("envelope-scans-over-limit",
     env(thrust_n=[0.5 + k for k in range(1000)], axes=[],
         planes=[{"name": "p", "x": axis()[0], "y": dict(axis()[0], name="w", field=Z, unit="deg/s"),
                  "rays": 10000, "scan_points": 10000, "tolerance": 0.01}]),
     ENV, 2, "the coarse scans take 100000000000 runs")

# Values whose arithmetic overflowed: a 1e-14 s run (shorter than the
# smallest step: exit 3), an orbit of 1e300 m (NaN steady values, or exit
# 3 near 1e100 m), a huge μ; and a 300-digit number in a message.
case("scenario-duration-below-a-step", json.dumps({"duration_s": 1e-14}), SIM, 2,
     "duration_s: must be at least 1e-6 s (shorter than the smallest step), got 1e-14")
case("scenario-orbit-radius-huge", json.dumps({"duration_s": 20, "params": {"a0_m": 1e300}}), SIM, 2,
     "params.a0_m: must be at most 1e12 (beyond any orbit about a planet), got 1e300")
case("scenario-table-factor-huge",
     json.dumps({"control": {"thrust_profile": {"kind": "table", "points": [{"t_s": 0, "factor": 0}, {"t_s": 0.5, "factor": 1e308}]}}}),
     SIM, 2, "control.thrust_profile.points[1].factor: must be in [0, 1e6], got 1e308")
case("scenario-mu-huge", json.dumps({"duration_s": 20, "params": {"mu_m3_s2": 1e300}}), SIM, 2,
     "params.mu_m3_s2: must be at most 1e21")
case("bench-rtol-beyond-doubles", "{}", "bench --quick --rtol 1e-300", 2,
     "--rtol: must be in [1e-12, 0.1] (the tight reference runs 1000× tighter), got 1e-300")
# Found by the second hunt: a tolerance of 1 ran (exit 0) to a false
# rupture; a Slurm job that its own `campaign run --threads` refuses.
case("scenario-rtol-one", json.dumps({"duration_s": 100, "tolerance": {"rtol": 1, "atol": 1}}), SIM, 2,
     "tolerance.rtol: must be at most 0.1 (the error of a step would be of the state's own size), got 1")
case("variant-atol-huge", camp(variants=[{"name": "a", "overrides": {}}, {"name": "b", "overrides": {"tolerance.atol": 1e300}}]),
     RUN, 2, "(tolerance.atol): must be at most 0.1 (the error of a step would be of the state's own size), got 1e300")
case("slurm-cpus-per-task-zero", camp(), SLURM + " --cpus-per-task 0", 2, "--cpus-per-task")
case("slurm-cpus-per-task-huge", camp(), SLURM + " --cpus-per-task 4294967295", 2, "--cpus-per-task")
case("simulate-sample-every-shown-short", "{}", SIM + " --sample-every=-1e300", 2,
     "--sample-every: must be a positive number of seconds, got -1e300")
case("scenario-number-shown-short", json.dumps({"params": {"node_mass_kg": -1e300}}), SIM, 2,
     "params.node_mass_kg: must be a positive finite number, got -1e300")

with open(os.path.join(ROOT, "cases.tsv"), "w", encoding="utf-8") as f:
    f.write("# input\tcommand\texit code\tmessage fragment (generated by gen.py)\n")
    for c in cases:
        f.write("\t".join(str(x) for x in c) + "\n")
print(len(cases), "cases")
