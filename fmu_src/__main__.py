"""``python -m fmu_src build [--dest DIR]``: build the gearbox FMU."""

import sys

from .build import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] == ["build"]:
        args = args[1:]
    main(args)
