"""The paper's tables of trained agents evaluated elsewhere without retraining (``benchmark
eval``): camera-perturbed goals (Table 8), other datasets and a second renderer (Table 2),
instance ImageNav (Table 9) and goals without background (supp. Table 6).

Registered through ``benchmark/report/table_defs.py``'s ``TABLES``.
"""

from __future__ import annotations

from benchmark.report.model import Claim, Row, TableDef

_BLIND = "Blind (reference, no goal, no vision)"
_PERTURBED, _NAV = "imagenav-perturbed", "imagenav"

CAMERA_PERTURBED = TableDef(
    name="camera_perturbed",
    title=(
        "ImageNav with perturbed goal cameras (height U(0.8, 1.5) m, pitch +-5 deg, HFOV "
        "60-120 deg; paper: Gibson; ours: houses/val, the mini profile: rooms/val, easy "
        "goals); agents trained on ImageNav and evaluated without retraining (benchmark eval)"
    ),
    paper_file="camera_perturbed.csv",
    profile_splits={"mini": ("rooms/val",)},
    rows=(
        # (label, the paper's label, task, agent, control, the task it was trained on)
        Row(_BLIND, None, _PERTURBED, "blind", "", "imagenav"),
        Row("Late Fusion (baseline)", "Baseline (no fusion)", _PERTURBED, "baseline", "", _NAV),
        Row("FGPrompt-EF (early fusion)", "FGPrompt-EF (Ours)", _PERTURBED, "ef", "", "imagenav"),
        Row("FGPrompt-MF (mid fusion)", "FGPrompt-MF (Ours)", _PERTURBED, "mf", "", "imagenav"),
        Row("FGPrompt-EF (shuffled goal)", None, _PERTURBED, "ef", "shuffled-goal", "imagenav"),
        Row("FGPrompt-MF (shuffled goal)", None, _PERTURBED, "mf", "shuffled-goal", "imagenav"),
        Row("FGPrompt-EF, unperturbed goals", None, "imagenav", "ef"),
        Row("FGPrompt-MF, unperturbed goals", None, "imagenav", "mf"),
    ),
    metrics=(("SR", "success"), ("SPL", "spl")),
    claims=(
        Claim(
            "MF beats EF under camera perturbation (SR)",
            "FGPrompt-MF (mid fusion)",
            "FGPrompt-EF (early fusion)",
            "SR",
        ),
        Claim(
            "EF beats the baseline under camera perturbation (SR)",
            "FGPrompt-EF (early fusion)",
            "Late Fusion (baseline)",
            "SR",
        ),
        Claim(
            "MF beats the baseline under camera perturbation (SR)",
            "FGPrompt-MF (mid fusion)",
            "Late Fusion (baseline)",
            "SR",
        ),
        Claim(
            "control: EF beats its shuffled-goal control under perturbation (SR)",
            "FGPrompt-EF (early fusion)",
            "FGPrompt-EF (shuffled goal)",
            "SR",
        ),
        Claim(
            "control: MF beats its shuffled-goal control under perturbation (SR)",
            "FGPrompt-MF (mid fusion)",
            "FGPrompt-MF (shuffled goal)",
            "SR",
        ),
        Claim(
            "EF loses SR under perturbation (unperturbed > perturbed)",
            "FGPrompt-EF, unperturbed goals",
            "FGPrompt-EF (early fusion)",
            "SR",
        ),
    ),
)

CROSS_DOMAIN = TableDef(
    name="cross_domain",
    title=(
        "Cross-domain ImageNav, trained on one dataset and evaluated zero-shot on others "
        "(paper: Gibson -> MP3D, HM3D; ours: the training rung -> houses-large/val, the "
        "MP3D analog, and houses-novel/val, the HM3D analog; easy goals under mini)"
    ),
    paper_file="cross_domain.csv",
    # The third group is ours only: the houses val scenes drawn by another renderer.
    settings=(
        ("MP3D", "houses-large/val"),
        ("HM3D", "houses-novel/val"),
        ("pybullet (ours only)", "houses-pybullet/val"),
    ),
    rows=(
        Row("Mem-Aug (the paper's row)", "Mem-Aug", "", ""),
        Row("NRNS (the paper's row)", "NRNS", "", ""),
        Row(_BLIND, None, "imagenav", "blind"),
        Row("ZER-style late fusion (baseline)", "ZER", "imagenav", "baseline"),
        Row("FGPrompt-EF (early fusion)", None, "imagenav", "ef"),
        Row("FGPrompt-MF (mid fusion)", "FGPrompt-MF (Ours)", "imagenav", "mf"),
    ),
    metrics=(("SR", "success"), ("SPL", "spl")),
    claims=(
        Claim(
            "MF beats ZER-style late fusion on MP3D (SR)",
            "FGPrompt-MF (mid fusion)",
            "ZER-style late fusion (baseline)",
            "SR MP3D",
        ),
        Claim(
            "MF beats ZER-style late fusion on HM3D (SR)",
            "FGPrompt-MF (mid fusion)",
            "ZER-style late fusion (baseline)",
            "SR HM3D",
        ),
        Claim(
            "control: MF beats the blind agent on MP3D (SR)",
            "FGPrompt-MF (mid fusion)",
            _BLIND,
            "SR MP3D",
        ),
        Claim(
            "control: EF beats the blind agent on MP3D (SR)",
            "FGPrompt-EF (early fusion)",
            _BLIND,
            "SR MP3D",
        ),
    ),
    paper_label="paper (Gibson ->)",
)

_IIN = "instance-imagenav"

INSTANCE_IMAGENAV = TableDef(
    name="instance_imagenav",
    title=(
        "Instance ImageNav (paper: trained on HM3D ImageNav, evaluated on the IIN test split; "
        "ours: trained on imagenav, evaluated without retraining (benchmark eval) on "
        "instance-imagenav houses/val: reach the object instance of the goal image among "
        "same-category distractors; easy goals under mini)"
    ),
    paper_file="instance_imagenav.csv",
    rows=(
        Row("Oracle (reference, privileged)", None, _IIN, "oracle"),
        Row(_BLIND, None, _IIN, "blind"),
        Row("Random (reference)", None, _IIN, "random"),
        Row("Late Fusion (baseline)", "Baseline (no fusion)", _IIN, "baseline", "", _NAV),
        Row("FGPrompt-EF (early fusion)", "FGPrompt-EF (Ours)", _IIN, "ef", "", _NAV),
        Row("FGPrompt-MF (mid fusion)", "FGPrompt-MF (Ours)", _IIN, "mf", "", _NAV),
        Row("FGPrompt-EF (shuffled goal)", None, _IIN, "ef", "shuffled-goal", _NAV),
        Row("FGPrompt-MF (shuffled goal)", None, _IIN, "mf", "shuffled-goal", _NAV),
    ),
    metrics=(("SR", "success"), ("SPL", "spl")),
    claims=(
        Claim(
            "MF beats EF on instance ImageNav (SR)",
            "FGPrompt-MF (mid fusion)",
            "FGPrompt-EF (early fusion)",
            "SR",
        ),
        Claim(
            "EF beats the baseline on instance ImageNav (SR)",
            "FGPrompt-EF (early fusion)",
            "Late Fusion (baseline)",
            "SR",
        ),
        Claim(
            "MF beats the baseline on instance ImageNav (SR)",
            "FGPrompt-MF (mid fusion)",
            "Late Fusion (baseline)",
            "SR",
        ),
        Claim(
            "control: EF beats the blind agent on instance ImageNav (SR)",
            "FGPrompt-EF (early fusion)",
            _BLIND,
            "SR",
        ),
        Claim(
            "control: EF beats its shuffled-goal control on instance ImageNav (SR)",
            "FGPrompt-EF (early fusion)",
            "FGPrompt-EF (shuffled goal)",
            "SR",
        ),
    ),
    paper_label="paper (HM3D -> IIN)",
)


_NOBG = "imagenav-nobg"

SUPP_BACKGROUND_CONTEXT = TableDef(
    name="supp_background_context",
    title=(
        "Supp. Table 6: goal images without background (paper: HM3D v2 semantic annotations "
        "zero walls, floors and other stuff; ours: objects and pictures segmented by "
        "rendering with and without them, imagenav-nobg; agents trained on imagenav, "
        "evaluated without retraining; "
        "the mini profile: rooms/val, easy goals)"
    ),
    paper_file="supp_background_context.csv",
    profile_splits={"mini": ("rooms/val",)},
    rows=(
        Row("FGPrompt-MF w/o background", "Ours w/o background", _NOBG, "mf", "", _NAV),
        Row("FGPrompt-MF w/ background", "Ours w/ background", _NAV, "mf"),
        Row("FGPrompt-EF w/o background", None, _NOBG, "ef", "", _NAV),
        Row("FGPrompt-EF w/ background", None, _NAV, "ef"),
        Row(_BLIND, None, _NAV, "blind"),
    ),
    metrics=(("SR", "success"), ("SPL", "spl")),
    claims=(
        Claim(
            "background context helps MF (w/ > w/o, SR)",
            "FGPrompt-MF w/ background",
            "FGPrompt-MF w/o background",
            "SR",
        ),
        Claim(
            "background context helps EF (w/ > w/o, SR)",
            "FGPrompt-EF w/ background",
            "FGPrompt-EF w/o background",
            "SR",
        ),
        Claim(
            "control: MF without background still beats the blind agent (SR)",
            "FGPrompt-MF w/o background",
            _BLIND,
            "SR",
        ),
    ),
    paper_label="paper (HM3D v2)",
)
