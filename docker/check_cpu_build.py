"""Fail the image build unless torch is a CPU build and no CUDA libraries were installed.

A torch from the wrong index (PyPI's Linux wheels are CUDA builds) works on a CPU too, so
nothing else would notice it: the image would only be several GB larger.
"""

import sys
from importlib import metadata

import torch

CUDA_ONLY = ("nvidia-", "cuda-", "triton")

cuda_packages = sorted(
    name
    for name in {dist.metadata["Name"].lower() for dist in metadata.distributions()}
    if name.startswith(CUDA_ONLY)
)
if torch.version.cuda is not None or cuda_packages:
    sys.exit(
        f"not a CPU build: torch {torch.__version__} (CUDA {torch.version.cuda}), CUDA packages "
        f"{', '.join(cuda_packages) or 'none'}; build with a CPU index (TORCH_INDEX_URL)"
    )
try:
    import torchvision  # noqa: F401 (a build for another torch fails on import)
except ModuleNotFoundError:
    pass  # the lite encoder's image has none
except Exception as error:  # its operators fail to register in more ways than one
    sys.exit(f"torchvision does not load beside torch {torch.__version__}: {error}")
print(f"torch {torch.__version__}: CPU build, no CUDA packages")
