"""The child process that runs CoACD for :func:`~.meshfile.decompose` (CoACD can crash or hang, so it
never runs in the caller's process): ``python -m maniskill_tooluse.geometry.coacd_child IN.npz OUT.npz``."""
import sys

from .meshfile import _child_main

if __name__ == "__main__":
    _child_main(sys.argv[1], sys.argv[2])
