"""The registry of params.yaml sections: section name -> typed dataclass.

`load_all` parses the whole file strictly (unknown sections and keys are errors naming them);
stages load only their own sections with `config.load_section`.
"""

from __future__ import annotations

from pathlib import Path

from opengraspgen.config import ParamsError, from_dict, read_params
from opengraspgen.decompose import DecomposeParams
from opengraspgen.evaluate import EvaluateParams
from opengraspgen.graspdata import DataParams
from opengraspgen.grippers import GripperParams
from opengraspgen.kappa import KappaParams
from opengraspgen.label import LabelParams
from opengraspgen.objects.build import ObjectsParams
from opengraspgen.pointcloud import CloudParams
from opengraspgen.resimulate import ResimulateParams
from opengraspgen.sample_on_generator import SampleParams
from opengraspgen.sampler import SamplerParams
from opengraspgen.sim import SimParams
from opengraspgen.train_discriminator import TrainDiscriminatorParams
from opengraspgen.train_generator import TrainGeneratorParams

SECTIONS: dict[str, type] = {
    "gripper": GripperParams,
    "objects": ObjectsParams,
    "decompose": DecomposeParams,
    "sampler": SamplerParams,
    "sim": SimParams,
    "label": LabelParams,
    "kappa": KappaParams,
    "data": DataParams,
    "clouds": CloudParams,
    "train_generator": TrainGeneratorParams,
    "sample_on_generator": SampleParams,
    "resimulate": ResimulateParams,
    "train_discriminator": TrainDiscriminatorParams,
    "evaluate": EvaluateParams,
}


def load_all(path: str | Path) -> dict[str, object]:
    raw = read_params(path)
    unknown = sorted(set(raw) - set(SECTIONS))
    if unknown:
        raise ParamsError(f"{path}: unknown section {unknown[0]!r} (known: {sorted(SECTIONS)})")
    missing = sorted(set(SECTIONS) - set(raw))
    if missing:
        raise ParamsError(f"{path}: missing section {missing[0]!r}")
    return {
        name: from_dict(cls, raw[name], f"{Path(path).name}: {name}")
        for name, cls in SECTIONS.items()
    }
