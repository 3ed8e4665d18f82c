"""Shared fixtures: the packaged FMUs (built by `make fmus`), one paper run per session, and the
native closed loop of eka-chain (`reach`, built by `make chain-probe`)."""

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parents[1] / "packaging"))

import cosim  # noqa: E402
from robotloop import chain_example  # noqa: E402


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "deep: a slow check of a third party that changes rarely (the importers "
        "libcosim and ecos, real Dask clusters, the wheel in a fresh venv); `make pytest-deep` "
        "(part of `make test-deep`) runs these, `make pytest` (part of `make test`) the others")


@pytest.fixture(scope="session")
def fmu_paths():
    paths = {name: cosim.fmu_path(name) for name in (cosim.ALLOCATOR, cosim.ARM)}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        pytest.fail(f"FMUs missing: {missing}; run `make fmus` (or `make pytest`)", pytrace=False)
    return paths


@pytest.fixture(scope="session")
def alloc_unit(fmu_paths):
    return cosim.Unit(fmu_paths[cosim.ALLOCATOR])


@pytest.fixture(scope="session")
def arm_unit(fmu_paths):
    return cosim.Unit(fmu_paths[cosim.ARM])


@pytest.fixture(scope="session")
def paper_run(fmu_paths):
    """The paper's 62 s scenario, default allocator, Gauss–Seidel through fmpy."""
    return cosim.run(fmu_paths[cosim.ALLOCATOR].parent, progress=False)


@pytest.fixture(scope="session")
def ssp_path(fmu_paths, tmp_path_factory):
    """The project's SSP, as `make ssp` writes it, around the FMUs under test."""
    return cosim.write_paper_ssp(fmu_paths[cosim.ALLOCATOR].parent,
                                 tmp_path_factory.mktemp("ssp") / "PaperSystem.ssp")


@pytest.fixture(scope="session")
def reach():
    """src/chain/examples/reach.rs's binary (CHAIN_REACH, else target/release/examples/reach)."""
    return chain_example("reach", "CHAIN_REACH")
