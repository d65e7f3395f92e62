"""Test set-up: offscreen rendering through EGL, chosen before mujoco is first imported, and
torch's CPU kernels at AVX2, chosen before torch is first imported."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
# torch picks its CPU kernels by the machine's instruction set; AVX-512 kernels round differently
# from AVX2 ones, and the tests' short trainings (tests/test_learned.py) end elsewhere on an
# AVX-512 machine. So AVX2, which every x86 machine the tests run on has.
os.environ.setdefault("ATEN_CPU_CAPABILITY", "avx2")


import pytest  # noqa: E402


@pytest.fixture
def two_torch_threads():
    """torch at two CPU threads for the test (the machine's cores), as it was before afterwards."""
    torch = pytest.importorskip("torch")
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)
