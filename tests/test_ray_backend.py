"""The same sweep gives the same rows on the local pool and on Ray."""

import pytest

from oac_drake.analysis.compare import RunSpec, run_many
from oac_drake.analysis.sweep import sweep
from oac_drake.metrics import TIMING_KEYS

ray = pytest.importorskip("ray", reason="Ray is the optional extra oac-drake[ray]")

# One worker of a parallel run (make test) starts these clusters, one at a time.
pytestmark = pytest.mark.xdist_group("ray")

# Timing figures differ from run to run; everything else must match exactly.
TIMING = TIMING_KEYS


def _comparable(rows):
    return sorted(
        tuple(sorted((k, repr(v)) for k, v in row.items() if k not in TIMING)) for row in rows
    )


@pytest.mark.slow
def test_local_and_ray_rows_are_identical(tmp_path):
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        kwargs = dict(
            trials=3,
            seed=5,
            controllers=["adaptive", "qp"],
            faults=["none", "noise", "fast_obstacle"],
            duration=0.6,
            progress=False,
        )
        local, _ = sweep(out=tmp_path / "local", workers=2, backend="local", **kwargs)
        remote, _ = sweep(out=tmp_path / "ray", workers=2, backend="ray", **kwargs)
    finally:
        ray.shutdown()
    assert len(local) == len(remote) == 6
    assert _comparable(local) == _comparable(remote)


def test_ray_failure_becomes_an_error_row(tmp_path):
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        spec = RunSpec(str(tmp_path / "missing.yaml"), "adaptive", 0.1, keep_series=False)
        (result,) = run_many([spec], 1, False, "t", backend="ray").values()
    finally:
        ray.shutdown()
    assert result["metrics"]["status"] == "error"
    assert "missing.yaml" in result["metrics"]["error"]


def test_a_running_clusters_address_passes_the_address_check():
    """The gRPC check before ray.init accepts a real head node's GCS address."""
    from oac_drake.analysis.run_checks import check_backend

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        check_backend("ray", ray.get_runtime_context().gcs_address)
    finally:
        ray.shutdown()
