"""The checks that compare and sweep run before any run: output folder, workers, backend, lengths.

Each refuses what would otherwise fail inside a worker (an error row, a
crash counted by a sweep) or hang (an unreachable Ray address, or a server
there that is not Ray's), with an error naming the command-line flag.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

from oac_drake.errors import InvalidInputError, excerpt

BACKENDS = ("local", "ray")

#: The most worker processes per core: beyond it they only wait for one another.
WORKERS_PER_CORE = 4

#: How long a Ray address may take to accept a TCP connection, and then to answer [s].
RAY_CONNECT_TIMEOUT = 5.0

#: What a gRPC client sends first: the HTTP/2 preface and an empty SETTINGS frame.
_HTTP2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
#: The frame type of the SETTINGS frame an HTTP/2 server answers with.
_HTTP2_SETTINGS = 4


def check_output_folder(out: str | Path, flag: str = "--out") -> Path:
    """Makes the output folder ``out`` and checks it takes files, before any run.

    An empty name is refused rather than read as the current folder.

    Raises:
        InvalidInputError: naming ``flag``, the path and why it cannot be used.
    """
    import tempfile

    if not isinstance(out, Path) and not str(out).strip():
        raise InvalidInputError(f"{flag} must be a folder name; got {excerpt(out)}")
    out = Path(out)
    try:
        if out.exists() and not out.is_dir():
            raise InvalidInputError(f"{flag} {excerpt(str(out))} is a file; give a folder")
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as error:
        raise InvalidInputError(
            f"{flag} {excerpt(str(out))} cannot hold the results: {error.strerror or error}"
        ) from None
    return out


def check_output_file(path: str | Path | None, flag: str) -> Path | None:
    """``path`` as a Path, refused before any work if no file can be written there.

    Creates the missing parent folders; leaves no file behind (a full disk is
    only found when writing: :func:`output_error`).

    Raises:
        InvalidInputError: naming ``flag``, the path and why.
    """
    if path is None:
        return None
    if not isinstance(path, (str, Path)) or not str(path):
        raise InvalidInputError(f"{flag} must be a file name; got {excerpt(path)}")
    target = Path(path)
    try:
        if target.is_dir():
            raise InvalidInputError(f"{flag} {excerpt(str(path))} is a folder; give a file name")
        existed = target.exists()
        target.parent.mkdir(parents=True, exist_ok=True)
        with open(target, "a"):
            pass
        if not existed:
            target.unlink()
    except OSError as error:
        blocking = next((p for p in target.parents if p.exists() and not p.is_dir()), None)
        why = f"{excerpt(str(blocking))} is a file" if blocking else error.strerror or error
        raise InvalidInputError(f"{flag} {excerpt(str(path))} cannot be written: {why}") from None
    return target


def max_workers() -> int:
    """The most worker processes a run may ask for: :data:`WORKERS_PER_CORE` per core."""
    return WORKERS_PER_CORE * (os.cpu_count() or 1)


def check_workers(workers: int | None) -> int | None:
    """``workers`` if it is None (the machine's cores) or an integer in [1, :func:`max_workers`].

    Raises:
        InvalidInputError: otherwise, naming the allowed range.
    """
    limit = max_workers()
    if workers is not None and not (
        isinstance(workers, int) and not isinstance(workers, bool) and 1 <= workers <= limit
    ):
        raise InvalidInputError(
            f"workers must be an integer in [1, {limit}] ({WORKERS_PER_CORE} per core), "
            f"or unset for the machine's cores; got {excerpt(workers)}"
        )
    return workers


def check_backend(backend: str, address: str | None) -> None:
    """Refuses an unknown ``backend``, and an ``address`` that cannot be used with it.

    With the "ray" backend, Ray must be installed and ``address`` (if given)
    must accept a TCP connection and answer it as a gRPC server does, each
    within :data:`RAY_CONNECT_TIMEOUT` seconds: ``ray.init`` retries an
    unreachable address forever, and waits forever on a server that is not
    Ray's.

    Raises:
        InvalidInputError: naming ``--backend`` or ``--address`` and why.
    """
    if backend not in BACKENDS:
        raise InvalidInputError(
            f"--backend: unknown backend {excerpt(backend)}; choose one of {list(BACKENDS)}"
        )
    if address is None or address == "":  # no address: Ray starts a local cluster
        return
    if backend != "ray":
        raise InvalidInputError(
            f"--address {excerpt(address)} is a Ray cluster address; it needs --backend ray "
            f"(the {backend!r} backend runs on this machine)"
        )
    import_ray()
    _check_ray_address(address)


def import_ray():
    """The ray module, or an error saying how to install it."""
    try:
        import ray
    except ImportError as error:
        raise InvalidInputError(
            "--backend ray needs Ray; install it with: pip install 'oac-drake[ray]'"
        ) from error
    return ray


def _check_ray_address(address: str) -> None:
    """Refuses a ``HOST:PORT`` (or ``ray://HOST:PORT``) that is no gRPC server, as Ray's head is.

    The address must take a TCP connection and answer gRPC's HTTP/2
    greeting. The greeting proves an HTTP/2 server, not Ray: another gRPC
    service passes.
    """
    if not isinstance(address, str) or not address.strip():
        raise InvalidInputError(f"--address must be HOST:PORT; got {excerpt(address)}")
    if address in ("auto", "local"):
        return  # Ray's own keywords: it finds (or starts) the cluster and fails fast
    host, _, port_text = address.removeprefix("ray://").rpartition(":")
    host = host.strip("[]")  # an IPv6 literal, [::1]:6379
    if not host or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise InvalidInputError(
            f"--address {excerpt(address)} is not HOST:PORT (a port in 1-65535), "
            "ray://HOST:PORT, 'auto' or 'local'"
        )
    # A cluster with TLS on answers only a TLS handshake: not greeted.
    tls = os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true")
    try:
        link = socket.create_connection((host, int(port_text)), timeout=RAY_CONNECT_TIMEOUT)
    except OSError as error:
        timed_out = isinstance(error, TimeoutError)
        reason = f"no answer in {RAY_CONNECT_TIMEOUT:g} s" if timed_out else error.strerror or error
        raise InvalidInputError(
            f"--address {excerpt(address)}: no Ray cluster answers there ({reason}); "
            "start one with 'ray start --head' or fix the address"
        ) from None
    with link:
        try:
            answers_grpc = tls or _answers_http2(link, RAY_CONNECT_TIMEOUT)
        except OSError as error:  # reset, or silent past the deadline
            answers_grpc = False
            silent = isinstance(error, TimeoutError)
            reason = f"it said nothing in {RAY_CONNECT_TIMEOUT:g} s" if silent else str(error)
        else:
            reason = "it does not answer gRPC's HTTP/2 greeting"
    if not answers_grpc:
        # ray.init would wait forever on a server that is not Ray's.
        raise InvalidInputError(
            f"--address {excerpt(address)}: the server there is not a Ray cluster ({reason}); "
            "give the head node's GCS address (HOST:6379 by default) or ray://HOST:10001"
        )


def _answers_http2(link: socket.socket, timeout: float) -> bool:
    """Whether the server on ``link`` answers an HTTP/2 greeting with SETTINGS within ``timeout`` s.

    Raises TimeoutError when the whole answer has not come by then.
    """
    deadline = time.monotonic() + timeout
    link.settimeout(timeout)
    link.sendall(_HTTP2_HELLO)
    header = b""
    while len(header) < 9:  # a frame header: length (3), type, flags, stream id (4)
        left = deadline - time.monotonic()
        if left <= 0.0:
            raise TimeoutError
        link.settimeout(left)
        chunk = link.recv(9 - len(header))
        if not chunk:  # closed without an answer
            return False
        header += chunk
    return header[3] == _HTTP2_SETTINGS


def check_run(scenario, duration: float | None) -> None:
    """Refuses a run of ``scenario`` that ``run_scenario`` would refuse for its length.

    Checked before any run starts, as ``simulate`` does: inside a worker the
    refusal would only become an error row (or a crash of a sweep).

    Raises:
        ScenarioError: ``duration`` (or the scenario's own) is shorter than a
            control period or takes too many steps; names the scenario.
    """
    from oac_drake.errors import ScenarioError
    from oac_drake.scenarios.run_length import check_run_length

    end = scenario.duration if duration is None else duration
    try:
        check_run_length(end, scenario.time_step, scenario.control_period)
    except ScenarioError as error:
        given = "its duration" if duration is None else f"duration {duration:g} s"
        raise ScenarioError(f"scenario {scenario.name!r} with {given}: {error}") from None


def output_error(out: Path, error: OSError, flag: str = "--out") -> InvalidInputError:
    """The error for ``out`` (a result file, or the folder of one) that could not be written."""
    written = Path(error.filename) if error.filename else out
    where = "" if written == out else f": {excerpt(str(written))}"
    return InvalidInputError(
        f"{flag} {excerpt(str(out))}{where} could not be written: {error.strerror or error}"
    )


def expand_names(values: list[str], everything: list[str], flag: str) -> list[str]:
    """'all' or names/files, comma- or space-separated, each at most once.

    A value that is an existing file is one item, commas and all.

    Raises:
        InvalidInputError: ``flag`` names nothing, or a name twice.
    """
    items = [
        v.strip()
        for value in values
        for v in ([value] if _is_file(value) else value.split(","))
        if v.strip()
    ]
    if not items:
        raise InvalidInputError(f"{flag} names nothing; give 'all' or one or more names")
    if items == ["all"]:
        return list(everything)
    repeated = sorted({item for item in items if items.count(item) > 1})
    if repeated:
        raise InvalidInputError(f"{flag} names {excerpt(repeated)} more than once")
    return items


def _is_file(value: str) -> bool:
    """Whether ``value`` names an existing file; a name the system cannot take names none."""
    try:
        return Path(value).is_file()
    except (OSError, ValueError):  # too long, or a NUL in it: left to the scenario's loader
        return False
