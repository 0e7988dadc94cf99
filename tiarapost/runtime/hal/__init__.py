"""LinuxCNC HAL playback (docs/linuxcnc.md): the generated HAL graph (:mod:`.config`), the HAL
session (:mod:`.session`) and the run on it (:mod:`tiarapost.runtime.linuxcnc`)."""
