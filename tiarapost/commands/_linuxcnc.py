"""play --backend linuxcnc: its options and the frame around the HAL run (docs/linuxcnc.md)."""
from __future__ import annotations

import os
import shutil
import tempfile

from ..errors import UsageError


def add_hal_arguments(parser) -> None:
    parser.add_argument("--hal-config", metavar="F.hal",
                        help="linuxcnc: the HAL file to load (from `tiarapost hal-config`, driver "
                             "lines filled in; its values from F.ini next to it); default: the "
                             "generated simulation variant")
    parser.add_argument("--hal-attach", action="store_true",
                        help="linuxcnc: play on the running HAL instance (its configuration "
                             "loaded already); it is left running, latched in the stop state")
    parser.add_argument("--hal-samples", metavar="F.txt",
                        help="linuxcnc: write every row halsampler recorded here (text, one "
                             "line per servo period; columns in the first line)")


def _check_ini(ini: str, machine) -> None:
    """A configuration generated for another machine file carries other gains: refuse."""
    import configparser

    cp = configparser.ConfigParser(inline_comment_prefixes=("#",), strict=False)
    try:
        cp.read(ini)
        h = cp.get("TIARA", "MACHINE_HASH", fallback=None)
    except configparser.Error as exc:
        raise UsageError(f"cannot read {ini}: {exc}") from None
    if h is not None and h != machine.hash:
        raise UsageError(f"{ini} was generated for another machine file (MACHINE_HASH {h[:12]}…, "
                         f"this machine {machine.hash[:12]}…): run tiarapost hal-config again")


def play(args, machine, rc, faults, logger, first, all_chunks, expected):
    """Start/attach HAL, then :func:`tiarapost.runtime.linuxcnc.play_on_hal` inside the common
    stop path (:func:`._runtime.drive`)."""
    from ..outputs import AtomicFile
    from ..runtime.hal import config as hc
    from ..runtime.hal.session import HalSession
    from ..runtime.linuxcnc import HalBackend, check_faults, play_on_hal
    from ._runtime import drive

    if args.realtime:
        raise UsageError("--realtime is for the Python loop: on --backend linuxcnc the loop "
                         "runs in HAL's servo thread")
    if args.hal_attach and args.hal_config:
        raise UsageError("--hal-attach plays on the loaded configuration: no --hal-config")
    simulated = not (args.hal_attach or args.hal_config)
    check_faults(faults, simulated=simulated)
    if args.start and not simulated:
        raise UsageError("--start places the simulated slides: not with --hal-config/--hal-attach")
    raw = AtomicFile(args.hal_samples, "wb", what="HAL samples") if args.hal_samples else None
    tmp = None
    try:
        if args.hal_attach:
            session = HalSession(attach=True)
        elif args.hal_config:
            hal = args.hal_config
            if not os.path.isfile(hal):
                raise UsageError(f"cannot read {hal}: no such HAL file")
            ini = os.path.splitext(hal)[0] + ".ini"
            if os.path.isfile(ini):
                _check_ini(ini, machine)
            session = HalSession(hal, ini if os.path.isfile(ini) else None)
        else:
            tmp = tempfile.mkdtemp(prefix="tiarapost-halcfg-")
            hc.write_config(tmp, machine, rc, simulate=True)
            session = HalSession(os.path.join(tmp, hc.SIM_HAL_FILE),
                                 os.path.join(tmp, hc.SIM_INI_FILE))
        if raw is not None:
            raw.file.write(("# " + " ".join(hc.SAMPLE_COLUMNS) + "\n").encode())
        backend = HalBackend(session)
        result = drive(backend, lambda stop: play_on_hal(
            backend, stop, machine, rc, first, all_chunks, expected=expected,
            start_mm=args.start, faults=faults, logger=logger,
            raw_out=raw.file if raw is not None else None))
        if raw is not None:
            raw.commit()
        return result
    finally:
        if raw is not None:
            raw.discard()
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
