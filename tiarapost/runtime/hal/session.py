"""A HAL instance for one run: started (and torn down) here, or an existing one attached to.

LinuxCNC's ``uspace`` build runs HAL in ``rtapi_app``: POSIX real-time on a PREEMPT_RT kernel,
POSIX non-real-time otherwise. Two facts shape this module:

* **root.** ``rtapi_app`` refuses to run as root unless ``RTAPI_UID`` names the (non-zero)
  user it should run as ("Refusing to run as root without fallback UID specified"; the
  variable is the one its own message documents). As root we set ``RTAPI_UID`` (``SUDO_UID``,
  else 65534 "nobody") and give that user the session's private ``RTAPI_FIFO_PATH``
  directory (``rtapi_app`` binds its socket there with the fallback UID's rights).
* **one HAL per host.** HAL lives in SysV shared memory under fixed keys, so two HAL sessions
  on one host are one session — and ``halcmd unload all`` would stop every other HAL user's
  components. As root each session therefore gets its own IPC namespace: a holder process
  (``unshare --ipc sleep``) owns it and every HAL command runs through ``nsenter --ipc``; no
  other HAL program on the host sees it, nor it them. Without root (a real machine's user)
  there is no namespace: starting refuses while another ``rtapi_app`` runs (attach instead).

Nothing started here survives :meth:`HalSession.close`: ``halcmd stop``, ``rtapi_app exit``,
then SIGKILL of what is left (our ``rtapi_app``, found by its ``RTAPI_FIFO_PATH``), the holder
and the directory.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time

from ...errors import RuntimeFault

#: the user ``rtapi_app`` runs as when we are root and ``RTAPI_UID``/``SUDO_UID`` say nothing
NOBODY_UID = 65534
LOAD_TIMEOUT_S = 30.0
CMD_TIMEOUT_S = 10.0
EXIT_WAIT_S = 5.0
HAL_PROGRAMS = ("halcmd", "halstreamer", "halsampler", "rtapi_app")


def available() -> str | None:
    """None when LinuxCNC's HAL programs are installed, else what is missing."""
    missing = [p for p in HAL_PROGRAMS if shutil.which(p) is None]
    return f"LinuxCNC HAL not installed (no {', '.join(missing)} on PATH; Debian: apt-get " \
        "install linuxcnc-uspace)" if missing else None


#: the programs of a HAL session (``halcmd`` starts ``rtapi_app``; play starts the others)
HAL_PROCESS_NAMES = ("rtapi_app", "halcmd", "halstreamer", "halsampler")
PR_SET_PDEATHSIG = 1


def hal_processes(fifo_path: str | None = None, names=("rtapi_app",),
                  prefix: bool = False) -> list[tuple[int, str]]:
    """Running (non-zombie) processes named one of ``names``, as (pid, name); with
    ``fifo_path``, only those whose ``RTAPI_FIFO_PATH`` is it (``prefix``: starts with it)."""
    tag = f"RTAPI_FIFO_PATH={fifo_path}".encode() if fifo_path is not None else None
    wanted = {n.encode() for n in names}
    found = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat", "rb") as f:
                stat = f.read()
            name = stat.split(b"(", 1)[1].rsplit(b")", 1)[0]
            if name not in wanted or stat.rsplit(b")", 1)[1].split()[0] == b"Z":
                continue
            if tag is not None:
                with open(f"/proc/{d}/environ", "rb") as f:
                    env = f.read().split(b"\0")
                if not any(e.startswith(tag) if prefix else e == tag for e in env):
                    continue
        except (OSError, IndexError):
            continue
        found.append((int(d), name.decode()))
    return found


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when play dies (even by SIGKILL), so no HAL program
    it started outlives it (halstreamer/halsampler end cleanly on SIGTERM)."""
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class HalSession:
    """``HalSession(hal, ini)`` loads ``hal`` (with ``ini``'s values) in a new HAL instance;
    ``HalSession(attach=True)`` uses the running one (nothing loaded, nothing torn down).

    :meth:`cmd` runs halcmd commands, :meth:`popen` starts halstreamer/halsampler in the same
    instance, :meth:`close` ends what was started."""

    def __init__(self, hal: str | None = None, ini: str | None = None, attach: bool = False):
        self.hal, self.ini, self.attach = hal, ini, attach
        self.env = dict(os.environ)
        self.prefix: list[str] = []
        self.mode = "attached" if attach else None
        self._dir = self._holder = None
        self._started = False
        self.live = False   # started or attached: HAL commands reach this instance

    # --- life cycle --------------------------------------------------------------------------
    def start(self) -> None:
        why = available()
        if why:
            raise RuntimeFault(why)
        if self.attach:
            out = self.cmd("show sig tiara-enable", check=False)
            if "tiara-enable" not in out:
                raise RuntimeFault("--hal-attach: no running HAL instance with the tiara-* "
                                   "signals (load the tiarapost hal-config file first)")
            self.live = True
            return
        self._dir = tempfile.mkdtemp(prefix="tiarapost-hal-")
        fifo = os.path.join(self._dir, "rtapi_fifo")
        self.env["RTAPI_FIFO_PATH"] = fifo
        if os.geteuid() == 0:
            uid = int(self.env.get("RTAPI_UID") or self.env.get("SUDO_UID") or 0) or NOBODY_UID
            self.env["RTAPI_UID"] = str(uid)
            os.chown(self._dir, uid, -1)
            self._private_ipc()
        if not self.prefix and hal_processes():
            raise RuntimeFault("a HAL instance is already running (rtapi_app): use --hal-attach "
                               "to play on it, or stop it (halrun -U)")
        self._started = self.live = True
        argv = ["halcmd"] + (["-i", self.ini] if self.ini else []) + ["-f", self.hal]
        # the output goes to a file: rtapi_app, started by halcmd, keeps inherited pipes open
        with open(os.path.join(self._dir, "load.log"), "w+b") as out:
            r = subprocess.run(self.prefix + argv, env=self.env, stdin=subprocess.DEVNULL,
                               stdout=out, stderr=subprocess.STDOUT, timeout=LOAD_TIMEOUT_S,
                               start_new_session=True)
            out.seek(0)
            text = out.read().decode(errors="replace")
        if r.returncode != 0:
            tail = "\n".join(ln for ln in text.splitlines() if "fallback_uid" not in ln)[-800:]
            raise RuntimeFault(f"halcmd could not load {self.hal}:\n{tail}")
        self.mode = ("POSIX realtime" if "Using POSIX realtime" in text else
                     "POSIX non-realtime" if "POSIX non-realtime" in text else "unknown")

    def _private_ipc(self) -> None:
        """Run this session in its own IPC namespace (needs CAP_SYS_ADMIN; without it — or
        without util-linux's unshare/nsenter — the session shares the host's HAL)."""
        if not (shutil.which("unshare") and shutil.which("nsenter")):
            return
        self._holder = subprocess.Popen(["unshare", "--ipc", "--", "sleep", "1d"],
                                        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL, start_new_session=True)
        ns = f"/proc/{self._holder.pid}/ns/ipc"
        for _ in range(500):   # until unshare has exec'ed sleep inside its namespace
            if self._holder.poll() is not None:   # not permitted here: the host's HAL
                self._holder = None
                return
            try:
                if os.readlink(ns) != os.readlink("/proc/self/ns/ipc"):
                    self.prefix = ["nsenter", f"--ipc={ns}", "--"]
                    return
            except OSError:
                pass
            time.sleep(0.01)

    def close(self) -> None:
        """Stop the thread and end everything this session started (idempotent)."""
        self.live = False
        if not self._started:
            return
        self._started = False
        for argv in (["halcmd", "stop"], ["rtapi_app", "exit"]):
            try:
                self._run(argv, CMD_TIMEOUT_S)
            except (OSError, subprocess.SubprocessError):
                pass
        fifo = self.env.get("RTAPI_FIFO_PATH")
        deadline = time.monotonic() + EXIT_WAIT_S
        while hal_processes(fifo) and time.monotonic() < deadline:
            time.sleep(0.05)
        for pid, _ in hal_processes(fifo):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        if self._holder is not None:
            self._holder.kill()
            self._holder.wait()
        if self._dir:
            shutil.rmtree(self._dir, ignore_errors=True)

    # --- commands ----------------------------------------------------------------------------
    def _run(self, argv, timeout):
        return subprocess.run(self.prefix + argv, env=self.env, stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              timeout=timeout, start_new_session=True)

    def cmd(self, *commands: str, check: bool = True) -> str:
        """Run halcmd ``commands`` (one per line) in this instance; their output."""
        r = subprocess.run(self.prefix + ["halcmd", "-s", "-f"], env=self.env,
                           input="\n".join(commands).encode() + b"\n", stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, timeout=CMD_TIMEOUT_S,
                           start_new_session=True)
        if check and r.returncode != 0:
            raise RuntimeFault(f"halcmd {'; '.join(commands)[:200]}: "
                               f"{r.stderr.decode(errors='replace').strip()[-300:]}")
        return r.stdout.decode(errors="replace")

    def values(self, *names: str, kind: str = "gets") -> list[str]:
        """The values of signals (``gets``) or pins/parameters (``getp``), as halcmd prints them."""
        out = self.cmd(*(f"{kind} {n}" for n in names)).split()
        if len(out) != len(names):
            raise RuntimeFault(f"halcmd {kind} {' '.join(names)}: unexpected output {out!r}")
        return out

    def popen(self, argv, die_with_parent: bool = False, **kw) -> subprocess.Popen:
        """Start a HAL program (halstreamer, halsampler, a persistent halcmd) in this instance.

        Every HAL program runs in its own session: a Ctrl-C or a ``kill`` of our process group
        reaches only this process, which then stops the run (the stop request goes through
        the halcmd these programs are). ``die_with_parent``: it gets SIGTERM when this
        process dies (``nsenter`` execs the program: the setting reaches it)."""
        if die_with_parent:
            kw["preexec_fn"] = _die_with_parent
        return subprocess.Popen(self.prefix + list(argv), env=self.env, start_new_session=True,
                                **kw)
