"""``external`` declared as data (read by the registry without importing :mod:`.external`)."""

from svrbench.methods.base import MethodSpec

SPEC = MethodSpec(
    id="external", target="svrbench.methods.external:ExternalMethod", kind="adapter",
    description="runs a command template (argv list) that writes a mesh",
    version="external", needs=("mask", "camera"),
    options={"command": "argv list with placeholders such as {image}, {mask}, {out}",
             "out": "where the mesh lands (default {out})", "cwd": "working folder", "env": "extra environment",
             "timeout_s": "seconds before the command is killed", "output_frame": "frame of the mesh it writes",
             "version": "a label for the results", "description": "one line for listings",
             "needs": "inputs it reads beyond the RGB view", "resources": "{gpu, ram_gb, cpu} requests"})
SPECS = (SPEC,)
