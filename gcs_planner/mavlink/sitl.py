"""ArduPilot SITL as a peer: start a real ArduCopter binary built for SITL, reach it over UDP on
loopback, stop it by its PID.

Each :class:`Sitl` runs in a working directory of its own (the firmware keeps ``eeprom.bin``
there, and ``-w`` wipes parameters and mission at start), with its own UDP port (SERIAL0 is a UDP
*client* to ``127.0.0.1:port``, so a ground station listens with ``udpin:127.0.0.1:port``) and its
own instance number (``-I``, which moves the firmware's other sockets). The simulated vehicle
stands at ``home``; ``speedup`` runs simulated time that many times faster than the wall clock,
and every firmware timer with it (ArduPilot's 8 s mission-upload timeout is 0.8 s of wall time at
speedup 10: radio-like links want speedup 1).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import random
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path
from types import TracebackType

from gcs_planner.errors import LinkError, TransferError, TransferTimeout
from gcs_planner.geo import GeoPoint
from gcs_planner.net import free_port

#: Where the binary lies relative to a checkout: ``../shared/sitl/arducopter`` beside it.
RELATIVE_BINARY = Path("shared") / "sitl" / "arducopter"
#: Overrides the search.
BINARY_ENV = "GCS_SITL_BINARY"
#: Where SITL stands unless told: ArduPilot's default (CMAC), also the scenarios' default origin.
DEFAULT_HOME = GeoPoint(-35.363261, 149.16523, 584.0)
#: SITL binds its RC-input UDP port at 5501 + 10 * instance.
_RC_IN_PORT = 5501


def find_binary(repository: Path) -> Path | None:
    """The SITL binary for a checkout at ``repository``: ``$GCS_SITL_BINARY``, else
    ``shared/sitl/arducopter`` in the nearest directory above the checkout that has one (a clone
    beside ``shared/``, or a git worktree one level further down). None if there is none."""
    override = os.environ.get(BINARY_ENV)
    if override:
        path = Path(override)
        return path if path.is_file() and os.access(path, os.X_OK) else None
    for parent in list(repository.resolve().parents)[:3]:
        path = parent / RELATIVE_BINARY
        if path.is_file() and os.access(path, os.X_OK):
            return path
    return None


def _udp_port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(("0.0.0.0", port))
        except OSError:
            return False
        return True


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """Linux: SIGTERM the firmware if the process that started it dies (a killed test run)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class Sitl:
    """One ArduCopter SITL process. ``start()`` returns once it heartbeats; use as a context
    manager or call ``stop()``. ``endpoint`` is what a ground station connects to."""

    def __init__(self, binary: Path, *, home: GeoPoint = DEFAULT_HOME, heading_deg: float = 0.0,
                 speedup: float = 10.0, port: int | None = None, instance: int | None = None,
                 defaults: Path | None = None, workdir: Path | None = None) -> None:
        self.binary = Path(binary)
        self.home = home
        self.heading_deg = heading_deg
        self.speedup = speedup
        self.port = port
        self.instance = instance
        self.defaults = defaults or self.binary.with_name("copter.parm")
        self._own_workdir = workdir is None
        self.workdir = workdir
        self.process: subprocess.Popen[bytes] | None = None

    @property
    def endpoint(self) -> str:
        if self.port is None:
            raise LinkError("SITL is not started")
        return f"udpin:127.0.0.1:{self.port}"

    @property
    def pid(self) -> int | None:
        return self.process.pid if self.process is not None else None

    def command(self) -> list[str]:
        home = self.home
        return [str(self.binary), "--model", "quad", "--speedup", f"{self.speedup:g}",
                "--defaults", str(self.defaults), "-w", "-I", str(self.instance),
                "--serial0", f"udpclient:127.0.0.1:{self.port}", "--serial1", "none",
                "--serial2", "none",
                "--home", f"{home.lat:.7f},{home.lon:.7f},{home.alt_amsl_m:.2f},"
                          f"{self.heading_deg:g}"]

    def start(self, timeout_s: float = 60.0) -> Sitl:
        """Start the firmware and wait (up to ``timeout_s``) for its first heartbeat."""
        if self.process is not None:
            return self
        if self.workdir is None:
            self.workdir = Path(tempfile.mkdtemp(prefix="gcs-sitl-"))
        self.workdir.mkdir(parents=True, exist_ok=True)
        if self.port is None:
            self.port = free_port(socket.SOCK_DGRAM)
        if self.instance is None:
            candidates = list(range(20, 400))
            random.Random(os.getpid() ^ self.port).shuffle(candidates)
            self.instance = next(n for n in candidates if _udp_port_free(_RC_IN_PORT + 10 * n))
        log = (self.workdir / "sitl.log").open("wb")
        try:
            self.process = subprocess.Popen(
                self.command(), cwd=self.workdir, stdin=subprocess.DEVNULL, stdout=log,
                stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
        except OSError as exc:
            raise LinkError(f"cannot start SITL {self.binary}: {exc.strerror or exc}") from None
        finally:
            log.close()
        try:
            self.wait_heartbeat(timeout_s)
        except BaseException:
            self.stop()
            raise
        return self

    def log_tail(self, lines: int = 15) -> str:
        if self.workdir is None:
            return ""
        try:
            text = (self.workdir / "sitl.log").read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def _check_running(self) -> None:
        if self.process is not None and self.process.poll() is not None:
            raise LinkError(f"SITL exited with code {self.process.returncode}:\n"
                            f"{self.log_tail()}")

    def wait_heartbeat(self, timeout_s: float) -> None:
        from gcs_planner.mavlink.client import MissionClient
        from gcs_planner.mavlink.link import PymavlinkLink

        deadline = time.monotonic() + timeout_s
        while True:
            self._check_running()
            link = PymavlinkLink(self.endpoint)
            try:
                MissionClient(link, endpoint=self.endpoint).connect(
                    timeout_s=min(2.0, max(0.1, deadline - time.monotonic())))
                return
            except TransferTimeout:
                if time.monotonic() >= deadline:
                    raise TransferTimeout(f"SITL sent no heartbeat within {timeout_s:g} s:\n"
                                          f"{self.log_tail()}") from None
            finally:
                link.close()

    def wait_ready(self, timeout_s: float = 60.0) -> GeoPoint:
        """Wait until the firmware takes missions (its storage answers MAV_MISSION_NO_SPACE
        for a moment after boot) and has a home from its GPS fix; return that home."""
        from gcs_planner.mavlink.client import MissionClient
        from gcs_planner.mavlink.link import PymavlinkLink

        deadline = time.monotonic() + timeout_s
        link = PymavlinkLink(self.endpoint)
        try:
            client = MissionClient(link, endpoint=self.endpoint)
            client.connect(timeout_s=timeout_s)
            while True:
                self._check_running()
                try:
                    client.clear(mission_type=0)
                    home = client.vehicle_home(timeout_s=1.0, position_fallback=False)
                    if home is not None:
                        return home
                except TransferError:
                    pass
                if time.monotonic() >= deadline:
                    raise TransferTimeout(f"SITL had no home (GPS fix) within {timeout_s:g} s")
                time.sleep(0.2)
        finally:
            link.close()

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM by PID (it exits within about 3 s), SIGKILL if it does not; remove the
        working directory made for it."""
        process, self.process = self.process, None
        if process is not None and process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(process.pid, signal.SIGTERM)
            try:
                process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(process.pid, signal.SIGKILL)
                process.wait(timeout_s)
        if self._own_workdir and self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)
            self.workdir = None

    def __enter__(self) -> Sitl:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
