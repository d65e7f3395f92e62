"""Run folders for tests: the figures a made-up success needs to pass the store's checks, and a
sealed folder turned into one as graspbench wrote them before it sealed its records."""

from __future__ import annotations

import json
from pathlib import Path

from graspbench.running.seal import KEY_FILE, SEAL_FIELD

#: The stage durations (s) of a success under the protocol's defaults (ur5-wrist-single's lift of
#: 12 cm takes 0.9 s, its hold 2 s), and what its record shows at the end of the hold.
SUCCESS_STAGES = dict(approach_s=1.5, close_s=0.4, lift_s=0.9, hold_s=2.0, place_s=1.4, return_s=0.9)
SUCCESS_HOLD = dict(lift_m=0.118, slip_m=0.002, turn_deg=1.5, hold_pads=2)
SUCCESS_MOTION_S = sum(SUCCESS_STAGES.values())


def unseal(folder: Path) -> Path:
    """Make a sealed run folder one as written before graspbench sealed its records: no key file,
    no seal in any line nor in the manifest (the records and the manifest otherwise as they were)."""
    (folder / KEY_FILE).unlink()
    path = folder / "trials.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    path.write_text("".join(json.dumps({k: v for k, v in r.items() if k != SEAL_FIELD}) + "\n" for r in rows))
    manifest = folder / "manifest.json"
    if manifest.exists():
        m = json.loads(manifest.read_text())
        m.pop(SEAL_FIELD, None)
        manifest.write_text(json.dumps(m, indent=2) + "\n")
    return folder
