"""The registry of params.yaml sections: section name -> typed dataclass.

`load_all` parses the whole file strictly (unknown sections and keys are errors naming them);
stages load only their own sections with `config.load_section`.
"""

from __future__ import annotations

from pathlib import Path

from opengraspgen.config import ParamsError, from_dict, read_params
from opengraspgen.evaluation.evaluate import EvaluateParams
from opengraspgen.grippers import GripperParams
from opengraspgen.labels.kappa import KappaParams
from opengraspgen.labels.label import LabelParams
from opengraspgen.labels.sampler import SamplerParams
from opengraspgen.learning.dataset import DataParams
from opengraspgen.learning.resimulate import ResimulateParams
from opengraspgen.learning.sample_on_generator import SampleParams
from opengraspgen.learning.train_discriminator import TrainDiscriminatorParams
from opengraspgen.learning.train_generator import TrainGeneratorParams
from opengraspgen.objects.build import ObjectsParams
from opengraspgen.parts.decompose import DecomposeParams
from opengraspgen.pointcloud import CloudParams
from opengraspgen.sim import SimParams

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
