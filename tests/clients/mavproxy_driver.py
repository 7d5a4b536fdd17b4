"""Run MAVProxy (ArduPilot's console ground station) as a subprocess in tests.

MAVProxy is driven the way a person drives it: commands typed on its standard input, results
read from its console output. This helper starts it against a ``udpin:`` port, feeds it
commands, waits for console lines that match a regular expression (with a timeout), stops it
cleanly and keeps everything it printed for failure messages::

    from clients.mavproxy_driver import MavproxyDriver, mavproxy_available

    pytestmark = pytest.mark.skipif(not mavproxy_available(), reason="MAVProxy not installed")

    with MavproxyDriver(f"udpin:127.0.0.1:{port}") as mp:
        mp.wait_connected(timeout=30)           # "online system 1"
        mp.wait_mode("LOITER")                   # "Mode LOITER" or the "LOITER> " prompt
        mp.set_px4_mode("POSCTL")                # PX4 vehicle: "long DO_SET_MODE 1 3 0"
        mp.set_mode("GUIDED")                    # ArduPilot vehicle: "mode GUIDED"
        assert mp.arm() == "ACCEPTED"            # "arm throttle"
        assert mp.load_mission(path) == "ACCEPTED"   # "wp load PATH" (QGC WPL 110 file)

Written against MAVProxy 1.8.74 (pymavlink 2.4.50). What it relies on:

* MAVProxy must run *interactive* (no ``--non-interactive`` / ``--daemon``): only then does it
  read commands from stdin (``input_loop`` in ``mavproxy.py``). A pipe works; ``input()`` then
  echoes the prompt (``"MAV> "``, later ``"<MODE>> "``) without a newline, so prompts run into
  the next printed line. Patterns are therefore searched (``re.search``), never anchored.
* Several commands may go on one line separated by ``;`` (MAVProxy splits them itself).
* ``--cmd`` runs before the first heartbeat (no target system, ArduPlane's mode table), so
  flight commands are sent on stdin after :meth:`wait_connected` instead.
* Closing stdin (EOF) is MAVProxy's clean exit: it unloads every module and exits with
  status **1** even then (``sys.exit(1)`` at the end of ``mavproxy.py``); ``exit`` is not a
  command unless ``set requireexit true``. SIGTERM alone does not stop an interactive MAVProxy
  blocked in ``input()``, so :meth:`stop` closes stdin first, then escalates. A
  "Exception in thread log_writer" traceback at exit is a harmless shutdown race in MAVProxy.
* Its output is block-buffered on a pipe; the child gets ``PYTHONUNBUFFERED=1``.
* ``HOME`` is pointed into the state directory so ``~/.mavproxy``, ``~/.mavinit.scr`` and
  ``~/.pymavlink/custom_mode_map.json`` of the person running the tests cannot change results.
* ``mode NAME`` is broken for PX4 autopilots: MAVProxy hands pymavlink's ``px4_map`` tuple to
  ``set_mode`` and prints "ERROR in command ['NAME']: required argument is not a float";
  :meth:`set_px4_mode` sends the raw DO_SET_MODE instead.

Console lines worth waiting for (printed by MAVProxy's modules):

* ``Detected vehicle 1:1 on link 0`` -- first HEARTBEAT of a (sysid, compid)
* ``online system 1`` -- target system locked on (first autopilot heartbeat)
* ``Mode LOITER`` -- flight mode announced (at most every 2 s; ``AP: ...`` lines are the
  vehicle's STATUSTEXTs, not MAVProxy's view)
* ``ARMED`` / ``DISARMED`` -- HEARTBEAT base_mode SAFETY_ARMED changed
* ``Got COMMAND_ACK: DO_SET_MODE: ACCEPTED`` -- any COMMAND_ACK (names minus ``MAV_CMD_`` and
  ``MAV_RESULT_``)
* ``Got MISSION_ACK: TYPE_MISSION: ACCEPTED`` -- any MISSION_ACK (names minus ``MAV_MISSION_``)
* ``Loaded 6 waypoints from FILE`` -- ``wp load`` read the file and sent MISSION_COUNT
* ``Sent all 6 waypoints`` -- the vehicle requested the last item
* ``Requesting 6 waypoints t=...`` then ``Saved 6 waypoints to PATH`` -- ``wp list``
  (nothing after "Requesting 0 waypoints" for an empty mission)
* ``waypoint 2`` -- MISSION_CURRENT.seq changed
* ``Received 13 parameters`` -- parameter download finished
* ``fence breach`` -- SYS_STATUS lacks the GEOFENCE health bit (harmless for a vehicle
  without a fence)
* ``Unknown mode X:`` / ``Unknown command 'x'`` / ``ERROR in command ...`` -- refused input
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ["MavproxyDriver", "MavproxyError", "MavproxyTimeout", "mavproxy_available"]


def mavproxy_available() -> bool:
    """True when the MAVProxy package can be imported by this interpreter."""
    return importlib.util.find_spec("MAVProxy") is not None


class MavproxyError(RuntimeError):
    """MAVProxy could not be started, or exited while a test was waiting on it."""


class MavproxyTimeout(MavproxyError, TimeoutError):
    """No console line matched within the timeout; the message carries the output's tail."""


class MavproxyDriver:
    """One MAVProxy process: start, send commands, wait for output, stop.

    ``master``        connection string, e.g. ``"udpin:127.0.0.1:14550"``.
    ``state_dir``     base directory for logs/tlogs and ``HOME`` (``--state-basedir``); a fresh
                      temporary directory when omitted (removed by :meth:`stop` unless
                      ``keep_state``).
    ``aircraft``      ``--aircraft`` name: logs go to ``state_dir/aircraft/logs/...``.
    ``default_modules``  ``--default-modules`` list; ``None`` keeps MAVProxy's own default
                      (log,signing,wp,rally,fence,ftp,param,relay,tuneopt,arm,mode,calibration,rc,
                      auxopt,misc,cmdlong,battery,terrain,output,adsb,layout; ``link`` is always loaded).
    ``param_ftp``     MAVProxy first tries to download parameters over MAVLink FTP
                      (``@PARAM/param.pck``) and falls back to PARAM_REQUEST_LIST about 3 s later;
                      False (the default here) skips the FTP attempt (``set param_ftp 0``).
    ``startup_commands``  commands run before the link is up (``--cmd``); only settings belong
                      here: mode/arm/wp commands sent then go to target system 0 before any
                      heartbeat and use ArduPlane's mode table.
    ``extra_args``    more MAVProxy options (never ``--non-interactive`` or ``--daemon``).
    ``echo``          also copy MAVProxy's output to this stream (e.g. ``sys.stderr``).

    Output positions: :meth:`send` moves a cursor to the end of the output seen so far, and
    :meth:`expect` searches from the cursor and moves it past the matching line, so
    ``send(...); expect(...)`` only matches what was printed after the command was sent. Pass
    ``since=0`` to search everything printed since start.
    """

    def __init__(
        self,
        master: str,
        *,
        state_dir: str | os.PathLike | None = None,
        aircraft: str = "test",
        source_system: int = 255,
        default_modules: str | None = None,
        param_ftp: bool = False,
        startup_commands: Sequence[str] = (),
        extra_args: Sequence[str] = (),
        env: dict[str, str] | None = None,
        keep_state: bool = False,
        echo=None,
        start: bool = True,
    ) -> None:
        for bad in ("--non-interactive", "--daemon"):
            if bad in extra_args:
                raise ValueError(f"{bad} stops MAVProxy from reading commands on stdin")
        self.master = master
        self._own_state = state_dir is None
        self.state_dir = Path(tempfile.mkdtemp(prefix="mavproxy-") if state_dir is None else state_dir)
        self.aircraft = aircraft
        self.keep_state = keep_state
        self.echo = echo
        self.argv = [
            sys.executable,
            "-m",
            "MAVProxy.mavproxy",
            f"--master={master}",
            f"--state-basedir={self.state_dir}",
            f"--aircraft={aircraft}",
            f"--source-system={source_system}",
        ]
        if default_modules is not None:
            self.argv.append(f"--default-modules={default_modules}")
        cmds = ([] if param_ftp else ["set param_ftp 0"]) + list(startup_commands)
        if cmds:
            self.argv.append("--cmd=" + ";".join(cmds))
        self.argv += list(extra_args)
        self._env = dict(os.environ if env is None else env)
        home = self.state_dir / "home"
        self._env.update(PYTHONUNBUFFERED="1", HOME=str(home), MAVLINK20="1")
        self._env.pop("DISPLAY", None)  # never let a module open a window
        self._home = home
        self.proc: subprocess.Popen | None = None
        self.returncode: int | None = None
        self._lines: list[str] = []  # complete lines
        self._partial = ""  # text after the last newline (e.g. a prompt)
        self._cursor = 0
        self._cond = threading.Condition()
        self._reader: threading.Thread | None = None
        self._eof = False
        if start:
            self.start()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> MavproxyDriver:
        if self.proc is not None:
            raise MavproxyError("already started")
        if not mavproxy_available():
            raise MavproxyError("MAVProxy is not installed in this interpreter (pip install MAVProxy)")
        self.state_dir.mkdir(parents=True, exist_ok=True)
        self._home.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            self.argv,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=self._env,
            cwd=self.state_dir,
            start_new_session=True,  # its own process group: stop() can end it and any child
        )
        self._reader = threading.Thread(target=self._read_loop, name="mavproxy-output", daemon=True)
        self._reader.start()
        return self

    def __enter__(self) -> MavproxyDriver:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int | None:
        """End MAVProxy: EOF on stdin (its clean exit), then SIGTERM, then SIGKILL of its group.

        Returns the exit status (1 is MAVProxy's normal status after a clean exit).
        """
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            try:
                proc.stdin.close()
            except OSError:
                pass
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGTERM)
                try:
                    proc.wait(timeout=3)
                except subprocess.TimeoutExpired:
                    self._signal_group(signal.SIGKILL)
                    proc.wait(timeout=5)
        else:
            try:
                proc.stdin.close()
            except OSError:
                pass
        if self._reader is not None:
            self._reader.join(timeout=5)
        self.returncode = proc.returncode
        if self._own_state and not self.keep_state:
            shutil.rmtree(self.state_dir, ignore_errors=True)
        return self.returncode

    def _signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)  # the group start_new_session made: only MAVProxy's own
        except ProcessLookupError:
            pass

    # ------------------------------------------------------------------ output
    def _read_loop(self) -> None:
        fd = self.proc.stdout.fileno()
        while True:
            try:
                chunk = os.read(fd, 65536)
            except OSError:
                chunk = b""
            if not chunk:
                break
            text = chunk.decode("utf-8", "replace").replace("\r\n", "\n").replace("\r", "\n")
            if self.echo is not None:
                try:
                    self.echo.write(text)
                    self.echo.flush()
                except (OSError, ValueError):
                    pass
            with self._cond:
                parts = (self._partial + text).split("\n")
                self._partial = parts.pop()
                self._lines.extend(parts)
                self._cond.notify_all()
        with self._cond:
            if self._partial:
                self._lines.append(self._partial)
                self._partial = ""
            self._eof = True
            self._cond.notify_all()

    @property
    def output(self) -> str:
        """Everything MAVProxy printed so far."""
        with self._cond:
            return "\n".join(self._lines + ([self._partial] if self._partial else []))

    @property
    def lines(self) -> list[str]:
        with self._cond:
            return list(self._lines)

    def tail(self, n: int = 40) -> str:
        with self._cond:
            rows = self._lines[-n:] + ([self._partial] if self._partial else [])
        return "\n".join(rows)

    def mark(self) -> int:
        """The current end of output, to pass as ``since=`` later."""
        with self._cond:
            return len(self._lines)

    def save_output(self, path: str | os.PathLike) -> Path:
        """Write the whole console output to ``path`` (for CI artefacts)."""
        p = Path(path)
        p.write_text(self.output + "\n")
        return p

    def expect(self, pattern: str | re.Pattern, timeout: float = 10.0, since: int | None = None) -> re.Match:
        """Wait for a console line matching ``pattern`` (``re.search``); return the match.

        Searches complete lines from ``since`` (default: the cursor, see the class doc) and
        the unfinished last line. Raises :class:`MavproxyTimeout` with the output's tail when
        nothing matches in ``timeout`` wall seconds, :class:`MavproxyError` if MAVProxy exits.
        """
        rx = re.compile(pattern) if isinstance(pattern, str) else pattern
        deadline = time.monotonic() + timeout
        pos = self._cursor if since is None else since
        with self._cond:
            while True:
                while pos < len(self._lines):
                    m = rx.search(self._lines[pos])
                    pos += 1
                    if m:
                        self._cursor = pos
                        return m
                if self._partial:
                    m = rx.search(self._partial)
                    if m:
                        self._cursor = len(self._lines)
                        return m
                if self._eof:
                    raise MavproxyError(
                        f"MAVProxy exited (status {self.proc.poll()}) before printing /{rx.pattern}/;"
                        f" its output ended:\n{self.tail()}"
                    )
                left = deadline - time.monotonic()
                if left <= 0:
                    raise MavproxyTimeout(
                        f"MAVProxy printed nothing matching /{rx.pattern}/ in {timeout:.1f} s;"
                        f" its output ended:\n{self.tail()}"
                    )
                self._cond.wait(min(left, 0.5))

    def expect_any(self, patterns: Sequence[str], timeout: float = 10.0, since: int | None = None):
        """Wait for the first of several patterns; returns (index, match)."""
        rx = re.compile("|".join(f"(?P<p{i}>{p})" for i, p in enumerate(patterns)))
        m = self.expect(rx, timeout, since)
        index = next(i for i in range(len(patterns)) if m.group(f"p{i}") is not None)
        return index, m

    # ------------------------------------------------------------------ input
    def send(self, line: str) -> None:
        """Type one command line (several commands may be joined with ``;``)."""
        if not self.alive():
            raise MavproxyError(f"MAVProxy is not running; its output ended:\n{self.tail()}")
        with self._cond:
            self._cursor = len(self._lines)
        try:
            self.proc.stdin.write(line.encode() + b"\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as e:
            raise MavproxyError(f"could not write to MAVProxy ({e}); its output ended:\n{self.tail()}") from e

    def command(self, line: str, expect: str | None = None, timeout: float = 10.0) -> re.Match | None:
        """``send(line)`` and, when ``expect`` is given, wait for it and return the match."""
        self.send(line)
        return None if expect is None else self.expect(expect, timeout)

    # ------------------------------------------------------------------ conveniences
    def wait_connected(self, timeout: float = 30.0) -> int:
        """Wait until MAVProxy locked onto a vehicle ("online system N"); returns N."""
        return int(self.expect(r"online system (\d+)", timeout, since=0).group(1))

    def wait_mode(self, mode: str, timeout: float = 15.0, since: int | None = None) -> None:
        """Wait until MAVProxy shows flight mode ``mode``.

        Matches MAVProxy's own announcement ("Mode LOITER", not the vehicle's "AP: Mode ...")
        or its prompt ("LOITER> "). The announcement is rate-limited (2 s) and skipped for a
        mode that returns before it was announced, so every second this also types an empty
        line, which makes MAVProxy print a fresh prompt carrying the current mode (updated on
        each HEARTBEAT). Mode names are pymavlink's ``mode_string_v10``: for PX4 e.g. LOITER,
        MISSION, OFFBOARD, POSCTL, RTL, LAND, TAKEOFF; for ArduCopter GUIDED, AUTO, RTL, LAND.
        """
        m = re.escape(mode)
        rx = re.compile(rf"(?:^|> )Mode {m}$|(?:^|\s){m}> ")
        deadline = time.monotonic() + timeout
        pos = self._cursor if since is None else since
        while True:
            try:
                self.expect(rx, min(1.0, max(0.0, deadline - time.monotonic())), since=pos)
                return
            except MavproxyTimeout:
                if time.monotonic() >= deadline:
                    raise MavproxyTimeout(
                        f"MAVProxy did not show mode {mode} in {timeout:.1f} s;"
                        f" its output ended:\n{self.tail()}"
                    ) from None
            pos = self.mark()
            self.send("")  # a fresh prompt shows the current mode

    def wait_params(self, timeout: float = 60.0) -> int:
        """Wait for the end of MAVProxy's parameter download; returns the count."""
        return int(self.expect(r"Received (\d+) parameters", timeout, since=0).group(1))

    def set_mode(self, mode: str, timeout: float = 10.0) -> str:
        """``mode NAME``; returns the COMMAND_ACK result word (e.g. ACCEPTED, UNSUPPORTED).

        Works for ArduPilot-type vehicles (autopilot=3): MAVProxy sends COMMAND_LONG
        DO_SET_MODE(param1=1 CUSTOM_MODE_ENABLED, param2=custom mode number). For a PX4 vehicle
        MAVProxy 1.8.74's ``mode NAME`` is broken (it passes pymavlink's px4_map tuple on and
        prints "ERROR in command [...]: required argument is not a float"); use
        :meth:`set_px4_mode` there.
        """
        i, m = self.expect_any(
            [
                r"Got COMMAND_ACK: DO_SET_MODE: (\w+)",
                r"Unknown mode \S+",
                r"No mode mapping available",
                r"ERROR in command .*",
            ],
            timeout,
            since=self._send_mark(f"mode {mode}"),
        )
        if i != 0:
            raise MavproxyError(f"MAVProxy refused 'mode {mode}': {m.group(0)}")
        return m.group(2)

    def set_px4_mode(self, mode: str, timeout: float = 10.0) -> str:
        """PX4 mode by pymavlink name (LOITER, MISSION, OFFBOARD, POSCTL, RTL, LAND, TAKEOFF...).

        Sends ``long DO_SET_MODE 1 MAIN SUB`` (MAVProxy's raw COMMAND_LONG command, module
        cmdlong) with main/sub from ``pymavlink.mavutil.px4_map``; returns the ACK result word.
        """
        from pymavlink import mavutil

        _base, main, sub = mavutil.px4_map[mode.upper()]
        line = f"long DO_SET_MODE 1 {main} {sub}"
        return self.command(line, r"Got COMMAND_ACK: DO_SET_MODE: (\w+)", timeout).group(1)

    def arm(self, timeout: float = 10.0) -> str:
        """``arm throttle``; returns the COMMAND_ACK result word."""
        return self.command("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: (\w+)", timeout).group(1)

    def disarm(self, timeout: float = 10.0) -> str:
        return self.command("disarm", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: (\w+)", timeout).group(1)

    def load_mission(self, path: str | os.PathLike, timeout: float = 30.0) -> str:
        """``wp load PATH``; returns the MISSION_ACK result word (ACCEPTED, UNSUPPORTED, ...).

        MAVProxy sends MISSION_COUNT, answers each MISSION_REQUEST(_INT) with MISSION_ITEM_INT
        and prints "Sent all N waypoints" when the last one was asked for; the vehicle's
        MISSION_ACK then prints "Got MISSION_ACK: TYPE_MISSION: <RESULT>".
        """
        mark = self._send_mark(f"wp load {path}")
        i, m = self.expect_any(
            [r"Got MISSION_ACK: TYPE_MISSION: (\w+)", r"Unable to load .*"], timeout, since=mark
        )
        if i != 0:
            raise MavproxyError(m.group(0))
        return m.group(2)

    def _send_mark(self, line: str) -> int:
        mark = self.mark()
        self.send(line)
        return mark

    def __repr__(self) -> str:
        state = "running" if self.alive() else f"exited {self.returncode}"
        return f"MavproxyDriver({self.master!r}, {state})"
