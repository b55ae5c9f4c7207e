"""The paper's tables that this suite regenerates, and the claims each one tests.

Row labels of the paper's side match ``method`` in ``results/paper/<file>.csv``
(transcribed from the paper). Add a table here and ``benchmark tables`` builds it.
"""

from __future__ import annotations

from benchmark.report.ablation_tables import (
    EARLY_FUSION,
    FILM_MAPPING,
    JOINT_MODELING,
    MF_DEPTH,
    SUPP_FILM_VS_ATTENTION,
    SUPP_FUSION_LAYER,
    SUPP_MAPPING_METHODS,
    SUPP_SF_REPRESENTATION,
)
from benchmark.report.model import Claim, Row, TableDef
from benchmark.report.transfer_tables import (
    _BLIND,
    _NAV,
    CAMERA_PERTURBED,
    CROSS_DOMAIN,
    INSTANCE_IMAGENAV,
    SUPP_BACKGROUND_CONTEXT,
)

_SHUFFLED = tuple(
    Row(f"{label} (shuffled goal)", None, "imagenav", agent, control="shuffled-goal")
    for label, agent in (
        ("Late Fusion", "baseline"),
        ("FGPrompt-SF", "sf"),
        ("FGPrompt-MF", "mf"),
        ("FGPrompt-EF", "ef"),
    )
)

FUSION = TableDef(
    name="fusion",
    title=(
        "Goal-prompting methods on ImageNav (paper: Gibson; ours: procedural houses/val, "
        "the mini profile: its 1-2-room rung rooms/val, easy goals)"
    ),
    paper_file="fusion.csv",
    profile_splits={"mini": ("rooms/val",)},
    budget="ablation",  # Table 3 is in the paper's ablation study (sec. 4.3): 50M steps
    rows=(
        Row("Blind (reference, no goal, no vision)", None, "imagenav", "blind"),
        Row("Late Fusion (baseline)", "Later Fusion (baseline)", "imagenav", "baseline"),
        Row(
            "FGPrompt-SF (skip fusion)",
            "Skip Fusion via keypoint matching (FGPrompt-SF)",
            "imagenav",
            "sf",
        ),
        Row(
            "FGPrompt-MF (mid fusion)", "Mid Fusion via FiLM layers (FGPrompt-MF)", "imagenav", "mf"
        ),
        Row(
            "FGPrompt-EF (early fusion)",
            "Early Fusion via joint modeling (FGPrompt-EF)",
            "imagenav",
            "ef",
        ),
        *_SHUFFLED,
    ),
    metrics=(("SR", "success"), ("SPL", "spl")),
    claims=(
        Claim(
            "EF beats late fusion on SR",
            "FGPrompt-EF (early fusion)",
            "Late Fusion (baseline)",
            "SR",
        ),
        Claim(
            "MF beats late fusion on SR", "FGPrompt-MF (mid fusion)", "Late Fusion (baseline)", "SR"
        ),
        Claim(
            "SF beats late fusion on SR",
            "FGPrompt-SF (skip fusion)",
            "Late Fusion (baseline)",
            "SR",
        ),
        Claim("MF beats SF on SR", "FGPrompt-MF (mid fusion)", "FGPrompt-SF (skip fusion)", "SR"),
        Claim(
            "EF beats MF on SPL", "FGPrompt-EF (early fusion)", "FGPrompt-MF (mid fusion)", "SPL"
        ),
        # Controls (not the paper's claims): does each agent use the goal at all?
        *(
            Claim(
                f"control: {name} beats its shuffled-goal control on SR",
                label,
                f"{name} (shuffled goal)",
                "SR",
            )
            for name, label in (
                ("FGPrompt-EF", "FGPrompt-EF (early fusion)"),
                ("FGPrompt-MF", "FGPrompt-MF (mid fusion)"),
                ("FGPrompt-SF", "FGPrompt-SF (skip fusion)"),
                ("Late Fusion", "Late Fusion (baseline)"),
            )
        ),
        Claim(
            "control: EF beats the blind agent on SR",
            "FGPrompt-EF (early fusion)",
            "Blind (reference, no goal, no vision)",
            "SR",
        ),
    ),
)

_EF18, _LF18 = "FGPrompt-EF (ResNet18, 6-channel)", "ResNet18 + IL (late fusion)"
_EF9, _LF9 = "FGPrompt-EF (ResNet9, 6-channel)", "ResNet9 + IL (late fusion)"

REARRANGEMENT = TableDef(
    name="rearrangement",
    title=(
        "1-phase rearrangement: paper = AI2-THOR (iTHOR) 1-Phase challenge; "
        "ours = ManiSkill3 tabletop (a different task: compare orderings, not values)"
    ),
    paper_file="rearrangement_ai2thor.csv",
    rows=(
        Row("Blind (reference, no goal, no vision)", None, "rearrange", "blind"),
        Row(_LF18, "ResNet18+IL Basline", "rearrange", "baseline:r18"),
        Row(_EF18, "Ours", "rearrange", "ef:r18"),
        Row(_LF9, None, "rearrange", "baseline"),
        Row(_EF9, None, "rearrange", "ef"),
        Row(f"{_EF9} (shuffled goal)", None, "rearrange", "ef", control="shuffled-goal"),
        Row(f"{_EF18} (shuffled goal)", None, "rearrange", "ef:r18", control="shuffled-goal"),
    ),
    metrics=(("Success", "success"), ("FixedStrict", "fixed_strict"), ("E", "energy_remaining")),
    splits=("tabletop/val",),
    claims=(
        Claim("EF beats the IL baseline on Success", _EF18, _LF18, "Success"),
        Claim("EF beats the IL baseline on FixedStrict", _EF18, _LF18, "FixedStrict"),
        Claim(
            "EF leaves less energy (E) than the IL baseline",
            _EF18,
            _LF18,
            "E",
            lower_is_better=True,
        ),
        Claim("EF beats late fusion with ResNet9 too (Success)", _EF9, _LF9, "Success"),
        Claim(
            "EF (ResNet9, the mini headline agent) beats the ResNet18 IL baseline (Success)",
            _EF9,
            _LF18,
            "Success",
        ),
        Claim(
            "control: EF (ResNet9) beats its shuffled-goal control on Success",
            _EF9,
            f"{_EF9} (shuffled goal)",
            "Success",
        ),
        Claim(
            "control: EF (ResNet9) beats the blind agent on Success",
            _EF9,
            "Blind (reference, no goal, no vision)",
            "Success",
        ),
    ),
    paper_label="paper (AI2-THOR)",
    scale={"energy_remaining": 1.0},
)

REARRANGEMENT_HARDER = TableDef(
    name="rearrangement_harder",
    title=(
        "Rearrangement, a harder split (ours only; the paper has no such split): "
        "held-out tabletop layouts with 4 or 5 of the 5 objects moved (`tabletop/val-hard`), "
        "the agents trained on 1-3 moved, evaluated without retraining"
    ),
    paper_file="rearrangement_ai2thor.csv",
    rows=(
        Row(_BLIND, None, "rearrange", "blind"),
        Row("Random (reference)", None, "rearrange", "random"),
        Row(_EF9, None, "rearrange", "ef"),
        Row(f"{_EF9} (shuffled goal)", None, "rearrange", "ef", control="shuffled-goal"),
    ),
    metrics=(("Success", "success"), ("FixedStrict", "fixed_strict"), ("E", "energy_remaining")),
    splits=("tabletop/val-hard",),
    claims=(
        Claim("control: EF (ResNet9) beats the blind agent on Success", _EF9, _BLIND, "Success"),
        Claim(
            "control: EF (ResNet9) beats its shuffled-goal control on Success",
            _EF9,
            f"{_EF9} (shuffled goal)",
            "Success",
        ),
    ),
    paper_label="paper (AI2-THOR)",
    scale={"energy_remaining": 1.0},
)


def _setting(
    backbone: str, sensors: str, split: str, pretrain: str = "N/A", memory: str = "no"
) -> str:
    """A ``setting`` of the paper's Table 1 / supp. Table 7 CSVs."""
    return (
        f"backbone={backbone}; pretrain={pretrain}; sensors={sensors}; memory={memory}; "
        f"split={split}"
    )


_PAPER_ONLY = (  # Table 1's other methods: (method, setting), the paper's rows only
    ("NTS", _setting("ResNet9", "RGBD+Pose", "A")),
    ("Act-Neur-SLAM", _setting("ResNet9", "RGB+Pose", "A")),
    ("SPTM", _setting("ResNet9", "RGB+Pose", "A")),
    ("ZSON", _setting("ResNet50", "RGB", "A", "OSD")),
    ("OVRL", _setting("ResNet50", "RGB", "A", "OSD")),
    ("OVRL-V2", _setting("ViT-Base", "RGB", "A", "HGSP")),
    ("Mem-Aug", _setting("ResNet18", "4 RGB", "A", memory="yes")),
    ("VGM", _setting("ResNet18", "4 RGB", "A", memory="yes")),
    ("OVRL (4 RGB)", _setting("ResNet50", "4 RGB", "A", "OSD")),
    ("TSGM", _setting("ResNet18", "4 RGB", "A", memory="yes")),
    ("NRNS (split B)", _setting("ResNet18", "RGBD", "B")),
)
_EF, _EF4, _EFB = (
    "FGPrompt-EF (ResNet9, 1 camera)",
    "FGPrompt-EF (ResNet9, 4 cameras)",
    "FGPrompt-EF (ResNet9, split B)",
)
_OURS = "FGPrompt-EF (Ours)"

SOTA_GIBSON = TableDef(
    name="sota_gibson",
    title=(
        "Table 1: against other ImageNav methods (the paper's rows are theirs; ours on the "
        "analog splits: houses/val for split A and its second sampler houses/val-b for "
        "split B; the mini profile: rooms/val and rooms/val-b, easy goals)"
    ),
    paper_file="sota_gibson.csv",
    profile_splits={"mini": ("rooms/val",)},
    rows=(
        *(
            Row(f"{m} (the paper's row)", m.split(" (")[0], "", "", paper_setting=st)
            for m, st in _PAPER_ONLY
        ),
        Row(_BLIND, None, _NAV, "blind"),
        Row("ZER-style late fusion (ours: baseline)", "ZER", _NAV, "baseline"),
        Row("FGPrompt-MF (ResNet9, 1 camera)", "FGPrompt-MF (Ours)", _NAV, "mf"),
        Row(_EF, _OURS, _NAV, "ef", paper_setting=_setting("ResNet9", "RGB", "A")),
        Row(
            "FGPrompt-EF (ResNet50, 1 camera)",
            _OURS,
            _NAV,
            "ef:r50",
            paper_setting=_setting("ResNet50", "RGB", "A"),
        ),
        Row(_EF4, _OURS, "imagenav-pano", "ef", paper_setting=_setting("ResNet9", "4 RGB", "A")),
        Row(_EFB, _OURS, _NAV, "ef", paper_setting=_setting("ResNet9", "RGB", "B"), split_b=True),
    ),
    metrics=(("SR", "success"), ("SPL", "spl")),
    claims=(
        Claim(
            "EF beats ZER-style late fusion (SR)",
            _EF,
            "ZER-style late fusion (ours: baseline)",
            "SR",
        ),
        Claim("EF with 4 cameras beats EF with 1 (SR)", _EF4, _EF, "SR"),
        Claim(
            "EF with ResNet50 beats EF with ResNet9 (SR)",
            "FGPrompt-EF (ResNet50, 1 camera)",
            _EF,
            "SR",
        ),
        Claim("control: EF beats the blind agent (SR)", _EF, _BLIND, "SR"),
    ),
)

SUPP_MEMORY_BASED = TableDef(
    name="supp_memory_based",
    title=(
        "Supp. Table 7: memoryless EF with 4 cameras against memory-based methods on "
        "split B (the paper's rows are theirs; ours: houses/val-b, the mini profile: "
        "rooms/val-b)"
    ),
    paper_file="supp_memory_based.csv",
    profile_splits={"mini": ("rooms/val",)},
    rows=(
        Row("VGM (the paper's row)", "VGM", "", ""),
        Row("TSGM (the paper's row)", "TSGM", "", ""),
        Row(_EFB, None, _NAV, "ef", split_b=True),
        Row(
            "FGPrompt-EF (ResNet9, 4 cameras, split B)", _OURS, "imagenav-pano", "ef", split_b=True
        ),
    ),
    metrics=(("SR", "success"), ("SPL", "spl")),
    claims=(
        Claim(
            "EF with 4 cameras beats EF with 1 on split B (SR)",
            "FGPrompt-EF (ResNet9, 4 cameras, split B)",
            _EFB,
            "SR",
        ),
    ),
)


TABLES = (
    SOTA_GIBSON,
    SUPP_MEMORY_BASED,
    FUSION,
    REARRANGEMENT,
    REARRANGEMENT_HARDER,
    CAMERA_PERTURBED,
    CROSS_DOMAIN,
    FILM_MAPPING,
    MF_DEPTH,
    EARLY_FUSION,
    JOINT_MODELING,
    SUPP_SF_REPRESENTATION,
    SUPP_FUSION_LAYER,
    SUPP_MAPPING_METHODS,
    SUPP_FILM_VS_ATTENTION,
    INSTANCE_IMAGENAV,
    SUPP_BACKGROUND_CONTEXT,
)
