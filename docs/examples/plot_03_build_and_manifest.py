"""
Build for a target and read the manifest
========================================

``pygen.build`` does what ``pygen build`` does: emit ``hinf.h`` and ``hinf.c``, cross-compile the
firmware of each target with ``arm-none-eabi-gcc`` and write the manifest ``hinf.json``, the one
contract between generation, build and the checks.
"""
import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import pygen

out = Path(tempfile.mkdtemp()) / "fw"
manifest = pygen.build(pygen.design(), target="all", out=out)
print(sorted(p.name for p in out.iterdir()))

# %%
# What the manifest says
# ----------------------
# The typed object ``pygen.build`` returns is the file it wrote.
assert json.loads((out / "hinf.json").read_text()) == json.loads(manifest.to_json())
print(f"{manifest.name}: {manifest.dims.nx} states, {manifest.multiply_adds} multiply-adds per step, "
      f"dt {manifest.dt} s, {manifest.realisation} realisation, {manifest.arithmetic}")
mcus = [t for t in manifest.targets if t != "host"]  # the host object has no image sizes
print("host:", manifest.targets["host"]["object"], " ".join(manifest.targets["host"]["cflags"])[:120], "...")
for target in mcus:
    entry = manifest.targets[target]
    print(f"{target:<11} {entry['part']}: flash {entry['flash_bytes']} B, RAM {entry['ram_bytes']} B, "
          f"hinf_step stack {entry['step_stack_bytes']} B")
for warning in manifest.warnings or ():
    print("warning:", warning)

# %%
# Sizes per target
# ----------------
targets = mcus
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
flash = [manifest.targets[t]["flash_bytes"] for t in targets]
ram = [manifest.targets[t]["ram_bytes"] for t in targets]
x = range(len(targets))
ax.bar([i - 0.2 for i in x], flash, width=0.4, label="flash")
ax.bar([i + 0.2 for i in x], ram, width=0.4, label="RAM")
ax.set_xticks(list(x), targets)
ax.set_ylabel("bytes")
ax.set_title("firmware image of the default controller, per target")
ax.legend()

# %%
# The header
# ----------
print((out / "hinf.h").read_text()[:1500])
