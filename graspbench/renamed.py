"""Identifiers graspbench has renamed: the old spelling, its new one (docs/names.md lists them).

The suites, tables, policies and networks were once numbered after their source papers
("seed 000" to "seed 004"); they are now named by set-up and by paper key. An old name given to
a command is refused with its new one, and a weights file written under an old network name loads
under the new name.
"""

from __future__ import annotations

RENAMED: dict[str, str] = {
    "seed000-single": "ur5-wrist-single",
    "seed000-multi": "ur5-wrist-multi",
    "seed001-rm65": "rm65-kinect-single",
    "seed000-table4": "duan2025-table4",
    "seed000-table5": "duan2025-table5",
    "seed001-table6": "dcsfc2023-table6",
    "seed003-table3": "weng-cascade-table3",
    "seed004-fig5": "rgbd-fusion-fig5",
    "fusion-004": "rgbd-fusion",
    "seed000": "duan2025",
}

RENAMED_NETS: dict[str, str] = {"fusion-004": "rgbd-fusion"}


def renamed_hint(name: str) -> str:
    """``" (renamed X; docs/names.md)"`` when ``name`` is an old identifier (with or without
    options in brackets), else ``""``: the tail of an unknown-name error."""
    base = name.split("[", 1)[0].split(":", 1)[0]
    new = RENAMED.get(base)
    return f" ({base} was renamed {new}: docs/names.md)" if new else ""


def current_net_name(name: str) -> str:
    """The network's name today for a name a weights file or checkpoint recorded."""
    return RENAMED_NETS.get(name, name)
