"""Bad input to compare, sweep, simulate and the model loader: one clear line, no traceback."""

import errno
import importlib
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from pydrake.multibody.plant import MultibodyPlant
from serial_arm import serial_arm_urdf

from oac_drake.cli import _check_arms, main
from oac_drake.errors import InvalidInputError, InvalidModelError
from oac_drake.model.arm import add_arm

RUN = ["--controllers", "adaptive", "--duration", "0.1"]


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _free_port() -> int:
    """A local port nothing listens on (bound, then released): connecting is refused."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# 1. Ray address


def test_an_unreachable_ray_address_fails_fast(tmp_path):
    pytest.importorskip("ray", reason="Ray is the optional extra oac-drake[ray]")
    address = f"127.0.0.1:{_free_port()}"
    argv = ["compare", "--scenarios", "elbow_sphere", *RUN, "--backend", "ray"]
    argv += ["--address", address, "--out", str(tmp_path / "out")]
    # In a child process: if ray.init retried forever, the timeout ends it.
    code = f"import sys; from oac_drake.cli import main; sys.exit(main({argv!r}))"
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert time.monotonic() - start < 90
    assert done.returncode == 2
    assert "--address" in done.stderr and address in done.stderr
    assert "Traceback" not in done.stderr


class _Listener:
    """A local TCP server that answers each connection with ``greeting`` (None: says nothing).

    With ``drip`` seconds, the greeting goes out a byte at a time, that long apart.
    """

    def __init__(self, greeting: bytes | None, drip: float = 0.0):
        import threading

        self._server = socket.create_server(("127.0.0.1", 0))
        self.address = f"127.0.0.1:{self._server.getsockname()[1]}"
        self._greeting, self._drip, self._open = greeting, drip, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                link, _ = self._server.accept()
            except OSError:
                return
            self._open.append(link)  # kept open: a silent server does not hang up
            try:
                for i in range(len(self._greeting or b"") if self._drip else 0):
                    link.sendall(self._greeting[i : i + 1])
                    time.sleep(self._drip)
                if self._greeting is not None and not self._drip:
                    link.sendall(self._greeting)
            except OSError:  # the check hung up first
                pass

    def close(self):
        for link in self._open:
            link.close()
        self._server.close()


SETTINGS_FRAME = bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])  # an empty HTTP/2 SETTINGS frame


@pytest.mark.parametrize(
    "greeting, drip, expected",
    [
        (b"SSH-2.0-OpenSSH_9.2\r\n", 0.0, "does not answer gRPC's HTTP/2 greeting"),
        (b"HTTP/1.1 400 Bad Request\r\n\r\n", 0.0, "does not answer gRPC's HTTP/2 greeting"),
        (None, 0.0, "it said nothing in 0.5 s"),
        (SETTINGS_FRAME, 0.2, "it said nothing in 0.5 s"),  # 1.8 s for 9 bytes: past the deadline
    ],
)
def test_an_address_whose_server_is_not_ray_is_refused_without_a_hang(
    greeting, drip, expected, monkeypatch
):
    """A port that takes the connection but is not Ray's (ray.init would wait there forever)."""
    from oac_drake.analysis import run_checks

    monkeypatch.setattr(run_checks, "RAY_CONNECT_TIMEOUT", 0.5)
    server = _Listener(greeting, drip)
    try:
        start = time.monotonic()
        with pytest.raises(InvalidInputError, match="is not a Ray cluster") as refused:
            run_checks._check_ray_address(server.address)
        assert time.monotonic() - start < 1.5  # one deadline, not one per byte
    finally:
        server.close()
    assert f"--address '{server.address}'" in str(refused.value)
    assert expected in str(refused.value)


def test_an_http2_server_passes_the_address_check():
    """The check asks for gRPC's greeting: a SETTINGS frame back, as Ray's head node sends."""
    from oac_drake.analysis.run_checks import _check_ray_address

    server = _Listener(SETTINGS_FRAME)
    try:
        _check_ray_address(server.address)
    finally:
        server.close()


def test_compare_refuses_a_server_that_is_not_ray_in_one_line(tmp_path, capsys, monkeypatch):
    pytest.importorskip("ray", reason="Ray is the optional extra oac-drake[ray]")
    from oac_drake.analysis import run_checks

    monkeypatch.setattr(run_checks, "RAY_CONNECT_TIMEOUT", 0.5)
    server = _Listener(b"SSH-2.0-OpenSSH_9.2\r\n")
    try:
        argv = ["compare", "--scenarios", "elbow_sphere", *RUN, "--backend", "ray"]
        assert main([*argv, "--address", server.address, "--out", str(tmp_path)]) == 2
    finally:
        server.close()
    assert "is not a Ray cluster" in _error_line(capsys)


@pytest.mark.parametrize("command", ["compare", "sweep"])
def test_an_address_without_the_ray_backend_is_refused(command, tmp_path, capsys):
    argv = [command, *RUN, "--address", "127.0.0.1:6379", "--out", str(tmp_path)]
    if command == "sweep":
        argv += ["--trials", "1"]
    assert main(argv) == 2
    err = _error_line(capsys)
    assert "--address" in err and "--backend ray" in err


def test_an_address_that_is_not_host_port_is_refused(tmp_path, capsys):
    pytest.importorskip("ray", reason="Ray is the optional extra oac-drake[ray]")
    argv = ["compare", "--scenarios", "elbow_sphere", *RUN, "--backend", "ray"]
    assert main([*argv, "--address", "nowhere", "--out", str(tmp_path)]) == 2
    assert "--address 'nowhere' is not HOST:PORT" in _error_line(capsys)


# 2. --arms


@pytest.mark.parametrize("command", ["compare", "sweep"])
@pytest.mark.parametrize("arms", [["bogus"], ["panda,bogus"], ["ur5", "bogus"]])
def test_unknown_arms_are_a_clear_error(command, arms, tmp_path, capsys):
    argv = [command, *RUN, "--arms", *arms, "--out", str(tmp_path)]
    assert main(argv) == 2
    err = _error_line(capsys)
    assert "--arms" in err and "bogus" in err
    assert all(name in err for name in ("panda", "ur5", "xarm7", "z1"))


def test_arms_may_be_comma_separated_or_all():
    assert _check_arms(["panda,ur5"]) == ["panda", "ur5"]
    assert _check_arms(["panda, ur5", "z1"]) == ["panda", "ur5", "z1"]
    assert _check_arms(["all"]) == ["panda", "ur5", "xarm7", "z1"]
    with pytest.raises(InvalidInputError, match="more than once"):
        _check_arms(["panda,panda"])


# 3. joint limits Drake asserts on


def _arm_with(tmp_path: Path, limit: str, joint_type: str = "revolute") -> Path:
    text = serial_arm_urdf(7).replace(
        '<limit lower="-2.9" upper="2.9" effort="150" velocity="2"/>', limit
    )
    text = text.replace('type="revolute"', f'type="{joint_type}"')
    path = tmp_path / "bad_limits.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize("joint_type", ["revolute", "continuous", "prismatic"])
def test_swapped_joint_limits_are_an_invalid_model(tmp_path, joint_type):
    path = _arm_with(
        tmp_path, '<limit lower="2" upper="-2" effort="150" velocity="2"/>', joint_type
    )
    with pytest.raises(
        InvalidModelError, match=r"joint 'joint1' has lower limit 2 above its upper limit -2"
    ):
        add_arm(MultibodyPlant(0.001), path)


def test_a_negative_velocity_limit_is_an_invalid_model(tmp_path):
    path = _arm_with(tmp_path, '<limit lower="-2" upper="2" effort="150" velocity="-1"/>')
    with pytest.raises(InvalidModelError, match=r"joint 'joint1' has velocity limit -1"):
        add_arm(MultibodyPlant(0.001), path)


def test_a_fixed_joints_limits_are_not_checked(tmp_path):
    # Drake ignores a fixed joint's <limit>: a tool flange's swapped limits load.
    text = serial_arm_urdf(7).replace(
        '<joint name="ee_joint" type="fixed">',
        '<joint name="ee_joint" type="fixed"><limit lower="0.1" upper="-0.1" velocity="-1"/>',
    )
    path = tmp_path / "fixed_limits.urdf"
    path.write_text(text)
    instance, _ = add_arm(MultibodyPlant(0.001), path)
    assert instance is not None


def test_an_unreadable_model_is_an_invalid_model(tmp_path, monkeypatch):
    import xml.etree.ElementTree as ET

    path = _arm_with(tmp_path, '<limit lower="-2" upper="2" effort="150" velocity="2"/>')

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(ET, "parse", refused)
    with pytest.raises(InvalidModelError, match="cannot read arm model"):
        add_arm(MultibodyPlant(0.001), path)


def test_an_empty_address_means_none():
    from oac_drake.analysis.run_checks import check_backend

    check_backend("local", "")
    check_backend("ray", "") if importlib.util.find_spec("ray") else None


def test_swapped_sdf_limits_are_an_invalid_model(tmp_path):
    path = tmp_path / "bad.sdf"
    path.write_text(
        '<sdf version="1.9"><model name="m"><link name="base"/><link name="l0"><inertial>'
        "<mass>1</mass><inertia><ixx>0.01</ixx><iyy>0.01</iyy><izz>0.01</izz></inertia>"
        '</inertial></link><joint name="j0" type="revolute"><parent>base</parent>'
        "<child>l0</child><axis><xyz>0 1 0</xyz><limit><lower>2</lower><upper>-2</upper>"
        "</limit></axis></joint></model></sdf>"
    )
    with pytest.raises(InvalidModelError, match="j0"):
        add_arm(MultibodyPlant(0.001), path, tip_frame="l0")


def test_simulate_on_an_arm_with_swapped_limits_is_a_clear_error(tmp_path, capsys):
    from oac_drake.scenarios.scenario import load_scenario

    path = _arm_with(tmp_path, '<limit lower="2" upper="-2" effort="150" velocity="2"/>')
    scenario = load_scenario("elbow_sphere").to_dict()
    scenario.update(arm_model=str(path), obstacles=[])
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(scenario))
    assert main(["simulate", "--scenario", str(tmp_path / "s.yaml"), "--duration", "0.1"]) == 2
    err = _error_line(capsys)
    assert "joint1" in err and "lower limit 2" in err


# 4. outputs that cannot be written


class _FakeResult:
    metrics = {"scenario": "elbow_sphere", "controller": "adaptive", "status": "completed"}


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("flag", ["--json", "--html"])
def test_a_full_disk_is_a_clear_error(flag, monkeypatch, capsys):
    import oac_drake.simulation

    # No simulation: only the write after it is under test.
    monkeypatch.setattr(oac_drake.simulation, "run_scenario", lambda *a, **k: _FakeResult())
    assert main(["simulate", "--scenario", "elbow_sphere", flag, "/dev/full"]) == 2
    err = _error_line(capsys)
    assert f"{flag} '/dev/full'" in err and "No space left on device" in err


def _full_disk(path):
    def fail(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    return fail


def _error_rows(specs, *args, **kwargs):
    return {
        s: {
            "metrics": {
                "scenario": "elbow_sphere",
                "controller": s.controller,
                "status": "error",
                "error": "x",
            },
            "series": None,
        }
        for s in specs
    }


def test_compare_reports_a_result_file_it_cannot_write(tmp_path, monkeypatch, capsys):
    # The module, not the function oac_drake.analysis exports under its name.
    compare = importlib.import_module("oac_drake.analysis.compare")

    monkeypatch.setattr(compare, "run_many", _error_rows)
    monkeypatch.setattr(compare, "_write_tables", _full_disk(tmp_path / "results.json"))
    argv = ["compare", "--scenarios", "elbow_sphere", *RUN, "--out", str(tmp_path)]
    assert main(argv) == 2
    err = _error_line(capsys)
    assert "results.json" in err and "No space left on device" in err


def test_sweep_reports_a_result_file_it_cannot_write(tmp_path, monkeypatch, capsys):
    compare = importlib.import_module("oac_drake.analysis.compare")
    sweep = importlib.import_module("oac_drake.analysis.sweep")

    monkeypatch.setattr(compare, "run_many", _error_rows)
    monkeypatch.setattr(sweep, "_write_results", _full_disk(tmp_path / "trials.json"))
    argv = ["sweep", "--trials", "1", "--faults", "none", *RUN, "--out", str(tmp_path)]
    assert main(argv) == 2
    err = _error_line(capsys)
    assert "trials.json" in err and "No space left on device" in err


@pytest.mark.parametrize("where", ["folder", "/proc/x/r.html", "under_a_file"])
def test_write_replay_checks_its_path_before_the_run(where, tmp_path, monkeypatch):
    import oac_drake.replay as replay

    def no_run(*args, **kwargs):
        raise AssertionError("the path must be refused before the run")

    monkeypatch.setattr(replay, "record_run", no_run)
    (tmp_path / "a_file").write_text("")
    path = {"folder": tmp_path, "under_a_file": tmp_path / "a_file" / "r.html"}.get(where, where)
    with pytest.raises(InvalidInputError, match="replay path"):
        replay.write_replay("elbow_sphere", "adaptive", path, duration=0.1)


# 5. run lengths simulate refuses


@pytest.mark.parametrize("command", ["compare", "sweep"])
@pytest.mark.parametrize("duration, why", [("0.0005", "control_period"), ("1e9", "steps")])
def test_run_lengths_simulate_refuses_are_refused_up_front(
    command, duration, why, tmp_path, capsys
):
    argv = [command, "--controllers", "adaptive", "--duration", duration, "--out", str(tmp_path)]
    if command == "sweep":
        argv += ["--trials", "2", "--faults", "none"]
    else:
        argv += ["--scenarios", "elbow_sphere"]
    assert main(argv) == 2
    err = _error_line(capsys)
    assert why in err and "duration" in err
    assert not (tmp_path / "trials.json").exists() and not (tmp_path / "results.csv").exists()


# 6. smaller


def test_an_unknown_bare_arm_name_lists_the_registry_arms():
    with pytest.raises(InvalidModelError, match="bogusarm") as error:
        add_arm(MultibodyPlant(0.001), "bogusarm")
    assert all(name in str(error.value) for name in ("panda", "ur5", "xarm7", "z1"))


def test_a_missing_model_file_is_still_file_not_found(tmp_path):
    with pytest.raises(InvalidModelError, match="file not found"):
        add_arm(MultibodyPlant(0.001), tmp_path / "missing.urdf")


def test_too_many_workers_are_refused(tmp_path, capsys):
    from oac_drake.analysis.run_checks import max_workers

    limit = max_workers()
    argv = ["compare", "--scenarios", "elbow_sphere", *RUN, "--out", str(tmp_path)]
    assert main([*argv, "--workers", str(limit + 1)]) == 2
    err = _error_line(capsys)
    assert "workers" in err and f"[1, {limit}]" in err
