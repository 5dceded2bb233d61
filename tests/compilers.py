"""Whether this machine has the C compiler setup.py's optional modules are built with."""

import os
import shutil
import sysconfig


def c_compiler() -> str | None:
    """The C compiler setuptools would call (CC, else Python's own), if it is on the PATH."""
    command = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"
    return shutil.which(command.split()[0])
