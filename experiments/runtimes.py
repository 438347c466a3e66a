"""`python -m experiments.runtimes`: one reverse step of the denoiser (200 grasps, the trained
models) in PyTorch and in ONNX Runtime -> reports/bench/runtimes.json.

ONNX Runtime is not a dependency of the project: `pip install onnxruntime onnx` into the venv
first (the registry's wheels; the script says so when they are missing). Measured, each the
median of 50 calls after 5 warm-ups, on the same inputs:
- torch_training_form: `GraspGenerator.eps` (the fusion over the concatenation, per grasp);
- torch_inference_form: `deploy.reverse.ReverseLoop.eps` (what `predict` runs);
- ort_fp32: that graph exported to ONNX (opset 17) and run by ONNX Runtime's CPU provider with
  2 intra-op threads and every graph optimisation, and its largest difference from PyTorch;
- ort_int8 and torch_int8: the same with the Linear layers' weights dynamically quantised to
  int8 (onnxruntime.quantization.quantize_dynamic; torch.ao.quantization.quantize_dynamic), and
  their largest difference from the float model's predicted noise (whose mean magnitude is
  reported beside it): a change of the grasps, not a faster way to the same ones.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Annotated

import numpy as np
import torch
import typer

from opengraspgen.deploy import options as opt
from opengraspgen.deploy.predictor import GraspPredictor
from opengraspgen.io import write_json
from opengraspgen.model.local_geometry import Context

app = typer.Typer(add_completion=False, help=__doc__)


class _Step(torch.nn.Module):
    def __init__(self, pred: GraspPredictor):
        super().__init__()
        self.reverse = pred.reverse

    def forward(self, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        return self.reverse.eps(x, bias)


def _median_ms(f, n: int = 50) -> float:
    for _ in range(5):
        f()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        out.append((time.perf_counter() - t0) * 1000)
    return round(statistics.median(out), 3)


@app.command()
def main(
    generator: opt.GeneratorOpt = opt.GENERATOR,
    discriminator: opt.DiscriminatorOpt = opt.DISCRIMINATOR,
    grasps: Annotated[int, typer.Option(help="Grasps in the step.")] = 200,
    out: Annotated[Path, typer.Option(help="Report JSON.")] = Path("reports/bench/runtimes.json"),
) -> None:
    """Time one denoiser step in PyTorch (both forms) and ONNX Runtime (float32, int8)."""
    try:
        import onnxruntime as ort
        from onnxruntime.quantization import QuantType, quantize_dynamic
    except ImportError:
        sys.exit("onnxruntime is not installed: .venv/bin/pip install onnxruntime onnx")
    pred = GraspPredictor.load(generator, discriminator)
    g, step = pred.generator, _Step(pred).eval()
    if g.local is not None:
        sys.exit(
            "this bench exports the embedding-only denoiser step; the generator reads local geometry"
        )
    torch.manual_seed(0)
    x = torch.randn(grasps, g.cfg.state_dim)
    obj = torch.randn(1, g.cfg.hidden)
    t = 5
    bias = pred.reverse.object_bias(obj) + pred.reverse.step_bias[t]
    index, tt = torch.zeros(grasps, dtype=torch.long), torch.full((grasps,), t)
    report: dict = {"grasps": grasps, "torch_threads": torch.get_num_threads()}
    with torch.no_grad(), tempfile.TemporaryDirectory() as tmp:
        ref = step(x, bias).numpy()
        report["eps_mean_abs"] = round(float(np.abs(ref).mean()), 4)
        ctx = Context(obj, None)
        report["torch_training_form_ms"] = _median_ms(lambda: g.eps(ctx, index, x, tt))
        report["torch_inference_form_ms"] = _median_ms(lambda: step(x, bias))
        fp32, int8 = Path(tmp) / "step.onnx", Path(tmp) / "step_int8.onnx"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                step,
                (x, bias),
                fp32,
                input_names=["x", "bias"],
                output_names=["eps"],
                dynamic_axes={"x": {0: "G"}, "eps": {0: "G"}},
                opset_version=17,
                dynamo=False,
            )
            quantize_dynamic(str(fp32), str(int8), weight_type=QuantType.QInt8)
            qstep = torch.ao.quantization.quantize_dynamic(step, {torch.nn.Linear}, torch.qint8)
        so = ort.SessionOptions()
        so.intra_op_num_threads = torch.get_num_threads()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        feed = {"x": x.numpy(), "bias": bias.numpy()}
        for name, path in (("ort_fp32", fp32), ("ort_int8", int8)):
            s = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
            report[f"{name}_ms"] = _median_ms(lambda s=s: s.run(None, feed))
            report[f"{name}_max_abs_diff"] = float(np.abs(s.run(None, feed)[0] - ref).max())
        report["torch_int8_ms"] = _median_ms(lambda: qstep(x, bias))
        report["torch_int8_max_abs_diff"] = float(np.abs(qstep(x, bias).numpy() - ref).max())
    report["onnxruntime"] = ort.__version__
    write_json(out, report)
    typer.echo(report)


if __name__ == "__main__":
    app()
