"""The ``metaray`` console script: the same command line as the native binary."""

import signal
import sys

from . import _metaray


def main() -> None:
    # Ctrl-C ends the process as it does the native binary (Python's handler would only set a
    # flag that the native code never reads).
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    sys.exit(_metaray.cli_main(["metaray", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
