"""The source papers' published physical-trial figures, as data: one :class:`PublishedTable` per
table (or figure) that ``graspbench reproduce`` puts beside graspbench's own numbers.

Every figure is written as the paper prints it (a string: ``"4.08"``, ``"10.4"``, ``"83.5"``),
so its printed digits are kept; the properties give numbers. ``tests/analysis/test_reproduce.py`` parses
the verbatim excerpts of each table (``tests/data/paper_tables/``) and checks every figure here
against them, and that each printed Final Score recomputes from Duan et al.'s formula
(0.6 x success fraction + 40 / time in s) to the printed digit.

A row's ``condition`` is the group it belongs to where a table has several (Weng et al.'s object
categories, the RGB-D fusion paper's clutter levels, ``"Total"``); None where the table has one. The RGB-D fusion paper gives
its Fig. 5 figures in the text only, approximately ("approximately 0.95"), as success fractions
with no attempt counts: those rows carry ``success_fraction`` and the paper's qualifier.
"""

from __future__ import annotations

from dataclasses import dataclass
from decimal import Decimal


@dataclass(frozen=True)
class Paper:
    key: str  # graspbench's key for the paper, e.g. "duan2025" (docs/names.md)
    file: str  # the paper's text in the project's seeds/ folder
    title: str
    short: str  # the method the paper proposes


@dataclass(frozen=True)
class PublishedRow:
    method: str  # the row's name as the table prints it, without its citation marker
    cite: str = ""  # the citation marker printed after it ("[44]"), "" if none
    means: str = ""  # what the name stands for where the table says "Ours"
    condition: str | None = None  # object category / clutter level / "Total"; None: the table's only group
    successes: int | None = None
    attempts: int | None = None
    success_pct: str | None = None  # the printed success rate (%), e.g. "98", "83.5"
    success_fraction: str | None = None  # the RGB-D fusion paper: the fraction the text gives, e.g. "0.95"
    qualifier: str = ""  # the RGB-D fusion paper: the text's word for how exact it is ("approximately")
    time_s: str | None = None  # the printed mean time per grasp (s)
    final_score: str | None = None  # the printed Final Score

    @property
    def name(self) -> str:
        """The method, spelt out where the paper says "Ours"."""
        return f"{self.means} ({self.method})" if self.means else self.method

    @property
    def rate(self) -> float | None:
        """The success fraction in [0, 1]: k/n where printed, else the printed rate or fraction."""
        if self.successes is not None and self.attempts:
            return self.successes / self.attempts
        if self.success_pct is not None:
            return float(self.success_pct) / 100.0
        return None if self.success_fraction is None else float(self.success_fraction)

    @property
    def time(self) -> float | None:
        return None if self.time_s is None else float(self.time_s)


@dataclass(frozen=True)
class PublishedTable:
    id: str  # "duan2025-table4"
    paper: Paper
    caption: str  # as printed
    rows: tuple[PublishedRow, ...]
    note: str = ""  # the table's footnote, or what the text says of its protocol
    trials: str = ""  # what the paper says of its trial counts

    @property
    def has_time(self) -> bool:
        return any(r.time_s is not None for r in self.rows)

    @property
    def has_final_score(self) -> bool:
        return any(r.final_score is not None for r in self.rows)

    def conditions(self) -> list[str | None]:
        out: list[str | None] = []
        for r in self.rows:
            if r.condition not in out:
                out.append(r.condition)
        return out


def printed_digits(figure: str) -> int:
    """Decimal places of a printed figure ("10.4" -> 1, "98" -> 0)."""
    return max(0, -Decimal(figure).as_tuple().exponent)


def round_half_up(x: float | Decimal, digits: int) -> str:
    """``x`` rounded as a printed table rounds it (half up, not to even), as text."""
    d = x if isinstance(x, Decimal) else Decimal(repr(float(x)))
    return str(d.quantize(Decimal(1).scaleb(-digits), rounding="ROUND_HALF_UP"))


DUAN2025 = Paper("duan2025", "000_3ab2ccbcb3cc790a.txt",
                "A Light-Weight Grasping Pose Estimation Method for Mobile Robotic Arms Based on Depthwise "
                "Separable Convolution (Actuators 2025)", "Grasp-DSC")
DCSFC2023 = Paper("dcsfc2023", "001_60563c69aa423b5d.txt",
                "Robotic Grasp Detection Network Based on Improved Deformable Convolution and Spatial Feature "
                "Center Mechanism (Biomimetics 2023)", "DCSFC-Grasp")
WENG_CASCADE = Paper("weng-cascade", "003_29bc57cd37215174.txt",
                "Enhancement of Real-Time Grasp Detection by Cascaded Deep Convolutional Neural Networks",
                "cascaded R-FCN + Angle-Net")
RGBD_FUSION = Paper("rgbd-fusion", "004_007dbd937816c45d.txt",
                "Research on Robotic Object Grasping and Detection Technology Based on Deep Learning and "
                "Computer Vision", "RGB-D fusion grasping system")

_DUAN2025_NOTE = ("Time indicates the average time taken by the mobile robotic arm to complete one grasping task "
                 "starting from the home position and returning to the home position.")

_CATEGORIES = (("Milk carton", 20, "100"), ("Ballpoint pen", 18, "90"), ("Plate", 17, "85"), ("Tape", 20, "100"),
               ("Screwdriver", 18, "90"), ("Pliers", 18, "90"))

TABLES: dict[str, PublishedTable] = {t.id: t for t in (
    PublishedTable(
        "duan2025-table4", DUAN2025, "Table 4. Comparison of results from single-object grasping experiment.",
        (PublishedRow("UPG", "[44]", successes=91, attempts=100, success_pct="91", time_s="4.83", final_score="8.8"),
         PublishedRow("Faster R-CNN + CBAM", "[45]", successes=94, attempts=100, success_pct="94", time_s="4.96",
                      final_score="8.6"),
         PublishedRow("Grasp-DSC", successes=98, attempts=100, success_pct="98", time_s="4.08", final_score="10.4")),
        note=_DUAN2025_NOTE,
        trials="100 single-object grasping attempts per algorithm"),
    PublishedTable(
        "duan2025-table5", DUAN2025, "Table 5. Comparison of results from multi-object grasping experiment.",
        (PublishedRow("UPG", "[44]", successes=96, attempts=100, success_pct="96", time_s="4.83", final_score="8.9"),
         PublishedRow("Faster R-CNN + CBAM", "[45]", successes=90, attempts=100, success_pct="90", time_s="4.98",
                      final_score="8.6"),
         PublishedRow("Grasp-DSC", successes=94, attempts=100, success_pct="94", time_s="4.09", final_score="10.3")),
        note=_DUAN2025_NOTE,
        trials="100 multi-object grasping attempts per algorithm"),
    PublishedTable(
        "dcsfc2023-table6", DCSFC2023, "Table 6. Physical grasping results in real-world scenarios.",
        (PublishedRow("GG-CNN", "[44]", successes=167, attempts=200, success_pct="83.5"),
         PublishedRow("GR-ConvNet", "[20]", successes=172, attempts=200, success_pct="86.0"),
         PublishedRow("TF-Grasp", "[21]", successes=152, attempts=165, success_pct="92.1"),
         PublishedRow("SE-ResUNet", "[43]", successes=369, attempts=400, success_pct="92.3"),
         PublishedRow("Ours", means="DCSFC-Grasp", successes=382, attempts=400, success_pct="95.5")),
        note="6-DoF Realman RM65 arm, Azure Kinect DK mounted eye-to-hand; no success criterion or time is given.",
        trials="as printed per row: 200 (GG-CNN, GR-ConvNet), 165 (TF-Grasp), 400 (SE-ResUNet, DCSFC-Grasp)"),
    PublishedTable(
        "weng-cascade-table3", WENG_CASCADE, "Table 3. Results of robotic grasp for different objects with different poses.",
        tuple(PublishedRow("cascaded R-FCN + Angle-Net", condition=c, successes=k, attempts=20, success_pct=pct)
              for c, k, pct in _CATEGORIES)
        + (PublishedRow("cascaded R-FCN + Angle-Net", condition="Total", successes=111, attempts=120,
                        success_pct="92.5"),),
        note="the robot and camera are not named; no success criterion or time is given.",
        trials="20 grasps per object category, 120 in all"),
    PublishedTable(
        "rgbd-fusion-fig5", RGBD_FUSION, "Fig. 5. Grasp success rate under different levels of scene clutter",
        (PublishedRow("proposed system", condition="low", success_fraction="0.95", qualifier="approximately"),
         PublishedRow("proposed system", condition="medium", success_fraction="0.88", qualifier="approximately"),
         PublishedRow("proposed system", condition="high", success_fraction="0.80", qualifier="close to"),
         PublishedRow("Baseline A", condition="low", success_fraction="0.90", qualifier="nearly"),
         PublishedRow("Baseline A", condition="high", success_fraction="0.70", qualifier="around"),
         PublishedRow("Baseline B", condition="low", success_fraction="0.85", qualifier="approximately"),
         PublishedRow("Baseline B", condition="high", success_fraction="0.60", qualifier="approximately")),
        note=("success = the object is lifted from a flat surface and held stably for several seconds; the "
              "figures are the text's reading of the plot (the plot itself is not in the paper's text); the text "
              "gives no medium-clutter figure for the baselines, and Baseline A's 0.70 is where 'the clutter "
              "level increases', taken as high clutter; the text compares GGCNN, DexNet 2.0 and GraspNet-based methods but "
              "does not say which of them Baselines A and B are."),
        trials="not stated ('the average result of multiple trials')"),
)}
