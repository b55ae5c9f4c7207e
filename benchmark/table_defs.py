"""The paper's tables that this suite regenerates, and the claims each one tests.

Row labels of the paper's side match ``method`` in ``results/paper/<file>.csv``
(transcribed from the paper). Add a table here and ``benchmark tables`` builds it.
"""

from __future__ import annotations

from benchmark.tables import Claim, Row, TableDef

_SHUFFLED = tuple(
    Row(f"{label} (shuffled goal)", None, "imagenav", agent, control="shuffled-goal")
    for label, agent in (("Late Fusion", "baseline"), ("FGPrompt-SF", "sf"),
                         ("FGPrompt-MF", "mf"), ("FGPrompt-EF", "ef"))
)  # fmt: skip

FUSION = TableDef(
    name="fusion",
    title=(
        "Goal-prompting methods on ImageNav (paper: Gibson; ours: procedural houses/val, "
        "the mini profile: its 1-2-room rung rooms/val, easy goals)"
    ),
    paper_file="fusion.csv",
    profile_splits={"mini": ("rooms/val",)},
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
    settings=(("MP3D", "houses-large/val"), ("HM3D", "houses-novel/val")),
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


def _ablation(name: str, title: str, paper_file: str, rows, claims) -> TableDef:
    """An ImageNav ablation table: ``rows`` = (our label, the paper's row, agent[:variant]),
    ``claims`` = (text, better label, worse label) on SR; SR and SPL columns."""
    return TableDef(
        name=name,
        title=f"{title} (paper: Gibson; ours: houses/val, the mini profile: rooms/val, easy goals)",
        paper_file=paper_file,
        profile_splits={"mini": ("rooms/val",)},
        rows=tuple(Row(label, paper, _NAV, agent) for label, paper, agent in rows),
        metrics=(("SR", "success"), ("SPL", "spl")),
        claims=tuple(Claim(text, better, worse, "SR") for text, better, worse in claims),
    )


FILM_MAPPING = _ablation(
    "film_mapping", "Table 4: how the goal's activations become FiLM parameters",
    "film_mapping.csv",
    [("no mapping (late fusion)", "N/A", "baseline"),
     ("semantic mapping", "Semantic Mapping", "mf:semantic"),
     ("fine-grained (FG/HR) mapping", "FG/HR Mapping", "mf")],
    [("fine-grained mapping beats semantic mapping", "fine-grained (FG/HR) mapping",
      "semantic mapping"),
     ("semantic mapping beats no mapping", "semantic mapping", "no mapping (late fusion)")],
)  # fmt: skip

MF_DEPTH = _ablation(
    "mf_depth", "Table 5: how many ResNet stages FiLM modulates", "mf_depth.csv",
    [("FiLM on stage 1", "1", "mf"), ("FiLM on stages 1-2", "2", "mf:depth2"),
     ("FiLM on all 4 stages", "4", "mf:depth4")],
    [("FiLM on stage 1 beats all 4 stages", "FiLM on stage 1", "FiLM on all 4 stages"),
     ("FiLM on stages 1-2 beats all 4 stages", "FiLM on stages 1-2", "FiLM on all 4 stages")],
)  # fmt: skip

EARLY_FUSION = _ablation(
    "early_fusion", "Table 6: how early fusion joins goal and observation", "early_fusion.csv",
    [("3D stack", "3D stack", "ef:stack3d"), ("edge concat", "Edge concat", "ef:edge"),
     ("channel concat (FGPrompt-EF)", "Channel concat", "ef")],
    [("channel concat beats edge concat", "channel concat (FGPrompt-EF)", "edge concat"),
     ("edge concat beats the 3D stack", "edge concat", "3D stack")],
)  # fmt: skip

JOINT_MODELING = _ablation(
    "joint_modeling", "Table 7: separate, tied and joint modelling of goal and observation",
    "joint_modeling.csv",
    [("separate encoders (late fusion)", "Separate modeling", "baseline"),
     ("tied encoder", "Tied modeling", "tied"),
     ("joint modelling (FGPrompt-EF)", "Joint modeling", "ef")],
    [("joint modelling beats the tied encoder", "joint modelling (FGPrompt-EF)",
      "tied encoder"),
     ("joint modelling beats separate encoders", "joint modelling (FGPrompt-EF)",
      "separate encoders (late fusion)")],
)  # fmt: skip

SUPP_SF_REPRESENTATION = _ablation(
    "supp_sf_representation", "Supp. Table 2: how skip fusion represents its matches",
    "supp_sf_representation.csv",
    [("match positions", "Position", "sf"), ("match descriptors", "Descriptors", "sf:descriptors"),
     ("descriptors and positions", "Descriptors + Position", "sf:both")],
    [("positions beat descriptors", "match positions", "match descriptors"),
     ("positions beat descriptors and positions", "match positions",
      "descriptors and positions")],
)  # fmt: skip

SUPP_FUSION_LAYER = _ablation(
    "supp_fusion_layer", "Supp. Table 3: which single stage FiLM modulates",
    "supp_fusion_layer.csv",
    [("FiLM at stage 1", "1", "mf"), ("FiLM at stage 2", "2", "mf:layer2"),
     ("FiLM at stage 3", "3", "mf:layer3"), ("FiLM at stage 4", "4", "mf:layer4")],
    [(f"stage 1 beats stage {k}", "FiLM at stage 1", f"FiLM at stage {k}") for k in (2, 3, 4)],
)  # fmt: skip

SUPP_MAPPING_METHODS = _ablation(
    "supp_mapping_methods", "Supp. Table 4: semantic mapping variants against FG/HR mapping",
    "supp_mapping_methods.csv",
    [("FG/HR mapping", "FG/HR", "mf"), ("semantic, each layer", "Semantic (each layer)",
      "mf:semantic"), ("semantic, last layer", "Semantic (last layer)", "mf:semantic-last")],
    [("FG/HR beats semantic mapping of each layer", "FG/HR mapping", "semantic, each layer"),
     ("FG/HR beats semantic mapping of the last layer", "FG/HR mapping",
      "semantic, last layer")],
)  # fmt: skip

SUPP_FILM_VS_ATTENTION = _ablation(
    "supp_film_vs_attention", "Supp. Table 5: FiLM against self-attention as the mid fusion",
    "supp_film_vs_attention.csv",
    [("self-attention", "Self-attention", "mf:attention"), ("FiLM (FGPrompt-MF)", "Ours", "mf")],
    [("FiLM beats self-attention", "FiLM (FGPrompt-MF)", "self-attention")],
)  # fmt: skip

TABLES = (FUSION, REARRANGEMENT, CAMERA_PERTURBED, CROSS_DOMAIN, FILM_MAPPING, MF_DEPTH,
          EARLY_FUSION, JOINT_MODELING, SUPP_SF_REPRESENTATION, SUPP_FUSION_LAYER,
          SUPP_MAPPING_METHODS, SUPP_FILM_VS_ATTENTION)  # fmt: skip
