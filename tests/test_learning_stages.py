"""The learning half of the DAG end to end on tiny real inputs, one CliRunner call per stage:
train_generator -> sample_on_generator -> resimulate -> train_discriminator (both variants) ->
evaluate; plus DDP under torchrun (2 processes, gloo) against 1 process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from typer.testing import CliRunner

from opengraspgen.pipeline.overrides import deep_merge
from opengraspgen.shards import NOT_SIMULATED, list_shards, read_shard, read_shard_meta
from tests.helpers import SMALL_ENCODER, cli_args

ROOT = Path(__file__).resolve().parents[1]
OVERRIDES = {
    "objects": {
        "procedural": {
            "families": ["box", "cylinder", "mug", "bottle", "bowl", "l_shape"],
            "count": 1,
        },
        "ycb": {"enabled": False},
        "workers": 1,
        "test_fraction": 0.34,
    },
    "decompose": {"workers": 1},
    "sampler": {"n_grasps": 24},
    "label": {"workers": 1},
    "clouds": {"num_points": 256, "image_size": 96, "min_visible_points": 16},
    "train_generator": {
        "steps": 6,
        "batch_objects": 2,
        "grasps_per_object": 8,
        "val_every": 3,
        "val_grasps": 16,
        "log_every": 2,
        "warmup_steps": 2,
        "partial_views": 1,
        "threads": 1,
        "model": {"hidden": 32, "n_res_blocks": 1, "encoder": SMALL_ENCODER},
    },
    "sample_on_generator": {"grasps_per_cloud": 6, "threads": 1},
    "resimulate": {"workers": 1},
    "train_discriminator": {
        "steps": 6,
        "batch_grasps": 64,
        "embed_views": 2,
        "hidden": 32,
        "n_res_blocks": 1,
        "val_every": 3,
        "log_every": 2,
        "warmup_steps": 2,
        "threads": 1,
    },
    "evaluate": {
        "grasps_per_cloud": 6,
        "bootstrap": 20,
        "workers": 1,
        "threads": 1,
        "fit_objects": 2,
    },
}


def invoke(module: str, args: list[str], code: int = 0):
    import importlib

    app = importlib.import_module(f"stages.{module}").app
    res = CliRunner().invoke(app, args)
    assert res.exit_code == code, f"{module}: {res.output}\n{res.exception!r}"
    return res


def at(d: Path, **names: str) -> list[str]:
    """Path options under d: at(w, out="parts") -> ["--out", str(w / "parts")]."""
    return cli_args(**{k: d / v for k, v in names.items()})


def run_stage(module: str, args: list[str], d: Path, **names: str) -> None:
    """Stage `module` with `args` and the path options `names` under d (see `at`)."""
    invoke(module, [*args, *at(d, **names)])


def resimulate(p: list[str], ws: Path, grasps: Path, out: Path, report: Path, code: int = 0):
    """The resimulate stage: `grasps` against ws's parts and offline labels, into `out`, the
    report and the timings (timings.json beside it) at `report`."""
    paths = cli_args(
        grasps=grasps, out=out, report=report, timings=report.with_name("timings.json")
    )
    return invoke("resimulate", [*p, *at(ws, parts="parts", offline="label"), *paths], code)


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    """Data half via the stage CLIs, in a temporary workspace (cwd-independent paths)."""
    w = tmp_path_factory.mktemp("learn")
    params = deep_merge(yaml.safe_load((ROOT / "params.yaml").read_text()), OVERRIDES)
    (w / "params.yaml").write_text(yaml.safe_dump(params))
    p = ["--params", str(w / "params.yaml")]
    invoke("objects", [*p, "--out", str(w / "objects")])
    p += at(w, objects="objects")
    run_stage("decompose", p, w, out="parts", cache_dir="cache", timings="t_dec.json")
    run_stage(
        "label", p, w, parts="parts", out="label", report="label.json", timings="t_label.json"
    )
    run_stage("kappa", p, w, shards="label", out="kappa.json")
    return w


def gen_args(w: Path, out: Path) -> list[str]:
    inputs = at(w, params="params.yaml", objects="objects", shards="label", kappa="kappa.json")
    n = out.name
    outputs = {"out": n, "plots": f"{n}_plots", "metrics": f"{n}_metrics.json"}
    return [*inputs, *at(out.parent, **outputs, timings=f"{n}_timings.json")]


def run_evaluation(ws: Path, p: list[str]) -> None:
    """The evaluation's stages as dvc.yaml chains them, into ws/eval (docs/design.md §14)."""
    common = [*p, *at(ws, offline="label", generator="gen")]
    for group in ("test", "fit", "table"):
        base = ws / "eval" / group
        g = [*common, "--group", group]
        run_stage("evaluate_sample", g, base, out="generated")
        if group != "table":  # the objects on the table: raw grasps only
            refine = [*g, *at(base, grasps="generated")]
            run_stage(
                "evaluate_refine", refine, base / "refined", out="generated", report="report.json"
            )
        if group == "test":  # the classical baseline, on the test objects only
            run_stage(
                "evaluate_baseline",
                common,
                base / "baseline",
                out="generated",
                report="report.json",
            )
        for d in (base, base / "refined", base / "baseline"):
            if (d / "generated").is_dir():
                resimulate(p, ws, d / "generated", d / "simulated", d / "simulation.json")
    discs = at(ws, disc_on_generator="disc_on_generator", disc_offline="disc_offline")
    outputs = {"report": "eval/report.json", "metrics": "eval.json", "curves": "curves"}
    run_stage("evaluate", [*common, *discs], ws, evaluation="eval", **outputs)


@pytest.fixture(scope="module")
def trained(ws):
    invoke("train_generator", gen_args(ws, ws / "gen"))
    p = ["--params", str(ws / "params.yaml"), "--objects", str(ws / "objects")]
    run_stage("sample_on_generator", p, ws, generator="gen", out="sampled", report="sampled.json")
    resimulate(p, ws, ws / "sampled", ws / "resim", ws / "resim.json")
    inputs = at(ws, offline="label", on_generator="resim", generator="gen")
    for v in ("on_generator", "offline"):
        d = f"disc_{v}"
        outputs = {
            "out": d,
            "plots": d + "_plots",
            "metrics": d + ".json",
            "timings": f"t_{d}.json",
        }
        run_stage("train_discriminator", [*p, *inputs, "--variant", v], ws, **outputs)
    run_evaluation(ws, p)
    return ws


def test_train_generator_writes_checkpoint_and_curves(trained):
    cfg = json.loads((trained / "gen" / "config.json").read_text())
    assert cfg["kind"] == "generator" and cfg["kappa"] > 0 and cfg["num_points"] == 256
    assert cfg["val_objects"], "a validation object is carved from the train split"
    torch.load(trained / "gen" / "weights.pt", weights_only=True)
    loss = (trained / "gen_plots" / "loss.csv").read_text().splitlines()
    assert loss[0] == "step,loss,lr" and len(loss) == 1 + 3
    val = (trained / "gen_plots" / "val.csv").read_text().splitlines()
    assert val[0].startswith("step,val_trans_err_m,val_rot_err_rad,val_coverage") and len(val) == 3
    m = json.loads((trained / "gen_metrics.json").read_text())
    assert m["final_loss"] > 0 and 0 <= m["val_coverage"] <= 1
    # params.yaml samples from an EMA of the weights: validation reports it and the raw weights
    assert cfg["train"]["ema_decay"] > 0 and 0 <= m["raw_val_coverage"] <= 1
    assert m["raw_val_trans_err_m"] != m["val_trans_err_m"]


def test_sampled_shards_are_unsimulated_with_scores(trained):
    shards = list_shards(trained / "sampled")
    train_ids = {
        r["id"]
        for r in json.loads((trained / "objects" / "manifest.json").read_text())["objects"]
        if r["split"] == "train" and r["status"] == "ok"
    }
    assert {p.stem for p in shards} == train_ids
    table, meta = read_shard(shards[0])
    assert set(table.column("source").to_pylist()) == {"on_generator"}
    assert set(table.column("outcome").to_pylist()) == {NOT_SIMULATED}
    assert table.column("score").null_count == 0
    assert meta.get("clouds").startswith("complete:0-5")


def test_resimulated_shards_keep_poses_and_match_the_offline_simulator(trained):
    offline_hash = read_shard_meta(list_shards(trained / "label")[0]).sim_params_hash
    for p in list_shards(trained / "resim"):
        t, meta = read_shard(p)
        s, _ = read_shard(trained / "sampled" / p.name)
        assert meta.sim_params_hash == offline_hash
        assert t.column("pose").equals(s.column("pose")) and t.column("score").equals(
            s.column("score")
        )
        assert min(t.column("outcome").to_pylist()) >= 0


def test_resimulate_refuses_a_different_simulator(trained, tmp_path):
    params = yaml.safe_load((trained / "params.yaml").read_text())
    params["sim"]["friction"] = 0.5
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    p = [*at(tmp_path, params="params.yaml"), *at(trained, objects="objects")]
    res = resimulate(p, trained, trained / "sampled", tmp_path / "r", tmp_path / "r.json", code=2)
    assert "differ from those of the offline labels" in res.output


def test_discriminators_trained_with_their_own_batch_mix(trained):
    on = json.loads((trained / "disc_on_generator.json").read_text())
    off = json.loads((trained / "disc_offline.json").read_text())
    assert on["variant"] == "on_generator" and off["variant"] == "offline"
    assert on["train_on_generator_pos"] + on["train_on_generator_neg"] > 0
    assert off["train_on_generator_pos"] + off["train_on_generator_neg"] == 0
    cfg = json.loads((trained / "disc_on_generator" / "config.json").read_text())
    gen = json.loads((trained / "gen" / "config.json").read_text())
    assert cfg["model"]["encoder"] == gen["model"]["encoder"]
    # the frozen encoder weights are the generator's, bit for bit
    d = torch.load(trained / "disc_on_generator" / "weights.pt", weights_only=True)
    g = torch.load(trained / "gen" / "weights.pt", weights_only=True)
    enc = [k for k in g if k.startswith("encoder.")]
    assert enc and all(torch.equal(d[k], g[k]) for k in enc)


def test_evaluate_writes_the_metrics_and_curves(trained):
    m = json.loads((trained / "eval.json").read_text())
    for k in (
        "auc/on_generator",
        "auc/offline",
        "auc/no_discriminator",
        "precision_top10/on_generator",
        "coverage/on_generator",
        "auc_diff/on_generator-offline/p_a_gt_b",
        "filtered/precision_top10/on_generator",
        "filtered/kept_fraction",
    ):
        assert k in m, k
    assert 0 <= m["filtered/kept_fraction"] <= 1
    # the training-object sample and the refined grasps, with the same rankings
    for pre in ("fit/", "refined/", "fit/refined/"):
        for k in ("success_rate", "auc/on_generator", "collision_share", "filtered/kept_fraction"):
            assert pre + k in m, pre + k
    # the other order: the filter on the raw grasps, then refinement (the same keep mask)
    for pre in ("", "fit/"):
        assert pre + "filter_then_refine/success_rate" in m
        assert m[pre + "filter_then_refine/kept_fraction"] == m[pre + "filtered/kept_fraction"]
    for pre in ("", "fit/", "refined/"):
        assert 0 <= m[pre + "axis/near_share"] <= 1
        assert 0 <= m[pre + "axis/near_pi/share"] <= 1
    # what a perfect generator would score against the same objects' labels
    for pre in ("", "fit/"):
        assert 0 <= m[pre + "floors/oracle/coverage"] <= 1
        assert m[pre + "floors/oracle/trans_err_cm"] > 0
        for k in ("floors/closing_err_median_deg", "floors/oracle/closing_err_median_deg"):
            assert m[pre + k] is None or 0 <= m[pre + k] <= 90  # None: no other pair within 1 cm
    # the classical baseline beside the generator, with intervals, and the two paired
    b = "baseline/cloud_antipodal/"
    for k in ("success_rate", "filtered/precision_top10"):
        low, high = m[f"{b}{k}_ci95_low"], m[f"{b}{k}_ci95_high"]
        assert m[b + k] is None or low <= m[b + k] <= high
    assert 0 <= m["baseline/cloud_antipodal/success_rate"] <= 1
    assert 0 < m["baseline/mesh_antipodal/success_rate"] <= 1
    d = "baseline/versus/success_rate/generator-cloud_antipodal/"
    assert m[d + "low"] <= m[d + "estimate"] <= m[d + "high"]
    assert m["success_rate_ci95_low"] <= m["success_rate"] <= m["success_rate_ci95_high"]
    # the test objects resting on a table: the same rankings, the table in the check
    t = "table/"
    assert 0 <= m[t + "table_collision_share"] <= m[t + "collision_share"] <= 1
    assert (
        m[t + "success_rate_ci95_low"] <= m[t + "success_rate"] <= m[t + "success_rate_ci95_high"]
    )
    f = t + "filtered/precision_top10"
    assert m[f + "/on_generator"] is None or (
        m[f + "_ci95_low/on_generator"]
        <= m[f + "/on_generator"]
        <= m[f + "_ci95_high/on_generator"]
    )
    report = json.loads((trained / "eval" / "report.json").read_text())
    assert report["n_units"]["table"] > 0
    assert report["test"]["baseline"]["sampling"]["n_grasps"] > 0
    assert len(report["objects"]["fit"]) == 2
    assert not set(report["objects"]["fit"]) & set(report["objects"]["test"])
    assert 0 <= report["test"]["refine"]["clear_fraction"] <= 1
    assert m["precision_top10/oracle"] >= max(
        m[f"precision_top10/{r}"] for r in ("on_generator", "offline", "random")
    )
    for name in ("on_generator", "offline", "no_discriminator", "random", "oracle"):
        pts = json.loads((trained / "curves" / f"{name}.json").read_text())
        assert pts and {"coverage", "precision", "threshold", "ranking"} <= set(pts[0])


def test_bench_sampling_noise_samples_as_the_evaluation_does(trained, tmp_path):
    """`make bench-sampling-noise` on the tiny pipeline: at the evaluation's noise scale it draws
    exactly the evaluation's grasps; at 1 (always added, the baseline) other ones."""
    from experiments.sampling_noise import app

    from opengraspgen.shards import poses_of

    ws = trained
    scale = yaml.safe_load((ws / "params.yaml").read_text())["evaluate"]["noise_scale"]
    work, out = tmp_path / "work", tmp_path / "noise.json"
    args = ["--params", str(ws / "params.yaml"), "--objects", str(ws / "objects")]
    args += ["--parts", str(ws / "parts"), "--offline", str(ws / "label")]
    args += ["--generator", str(ws / "gen"), "--disc-on-generator", str(ws / "disc_on_generator")]
    args += cli_args(work=work, out=out, scales=scale, bootstrap="20")
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    report = json.loads(out.read_text())
    assert report["scales"] == [1.0, scale] and set(report["groups"]) == {"test", "fit"}
    assert set(report["groups"]["test"]["success_minus_trained"]) == {f"{scale:g}"}
    evaluated = list_shards(ws / "eval" / "test" / "generated")
    assert evaluated
    for path in evaluated:
        want = poses_of(read_shard(path)[0])
        same = poses_of(read_shard(work / "test" / f"noise_{scale:g}" / "generated" / path.name)[0])
        other = poses_of(read_shard(work / "test" / "noise_1" / "generated" / path.name)[0])
        assert np.array_equal(same, want) and not np.allclose(other, want)


def test_bench_coverage_reports_the_generator_and_the_oracle(trained, tmp_path):
    """`make bench-coverage` on the tiny pipeline: coverage of nested draws, generator and oracle,
    for the test and fit objects, every number a share."""
    from experiments.coverage import KEYS, app

    ws, out = trained, tmp_path / "coverage.json"
    args = ["--params", str(ws / "params.yaml"), "--objects", str(ws / "objects")]
    args += ["--offline", str(ws / "label"), "--generator", str(ws / "gen")]
    res = CliRunner().invoke(app, [*args, *cli_args(grasps="8", counts="4,8", out=out)])
    assert res.exit_code == 0, res.output
    report = json.loads(out.read_text())
    assert set(report["groups"]) == {"test", "fit"} and report["roll_spacing_deg"] > 0
    for g in report["groups"].values():
        assert g["units"] > 0 and set(g["generator"]) == {"4", "8"}
        for m in (*g["generator"].values(), *g["oracle"].values()):
            assert set(m) == set(KEYS)
            assert all(0 <= v <= 1 for v in m.values() if v is not None)  # None: nothing near
        assert g["generator"]["8"]["coverage"] >= g["generator"]["4"]["coverage"]
    bad = CliRunner().invoke(app, [*args, *cli_args(grasps="8", counts="16", out=out)])
    assert bad.exit_code != 0 and "--counts" in bad.output


@pytest.mark.slow
def test_ddp_two_processes_match_one(ws, tmp_path):
    """torchrun, 2 CPU processes (gloo) vs 1 process: same global batch -> same weights."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    one = tmp_path / "one"
    two = tmp_path / "two"
    cmd = [sys.executable, "-m", "stages.train_generator"]
    subprocess.run([*cmd, *gen_args(ws, one)], check=True, env=env, cwd=ROOT, capture_output=True)
    run = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc_per_node=2",
        "-m",
        "stages.train_generator",
        *gen_args(ws, two),
    ]
    r = subprocess.run(run, check=False, env=env, cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    a = torch.load(one / "weights.pt", weights_only=True)
    b = torch.load(two / "weights.pt", weights_only=True)
    assert json.loads((two.parent / "two_timings.json").read_text())["processes"] == 2
    worst = max(float((a[k] - b[k]).abs().max()) for k in a)
    assert worst < 1e-4, f"DDP weights differ from 1-process weights by {worst}"


def test_the_gpu_check_trains_and_reports_on_a_cpu_too(ws, tmp_path):
    """`make gpu-check`'s path (experiments.gpu_check) with a tiny override instead of
    params-large.yaml, on the CPU: it trains the steps and reports their speed and validation."""
    from experiments.gpu_check import app

    large = tmp_path / "large.yaml"
    large.write_text(yaml.safe_dump({"train_generator": {"batch_objects": 3}}))
    out = tmp_path / "gpu_check.json"
    args = [
        *at(ws, params="params.yaml", objects="objects", shards="label", kappa="kappa.json"),
        *cli_args(large=large, steps=2, device="cpu", out=out),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    r = json.loads(out.read_text())
    assert r["steps"] == 2 and r["device"] == "cpu"
    assert r["timings"]["steps_per_second"] > 0
    assert r["batch"]["objects"] == 3  # the override file merged over the params
    assert "val_coverage" in json.dumps(r["validation"])
