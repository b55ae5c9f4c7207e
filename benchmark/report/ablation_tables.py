"""The paper's ImageNav ablation tables (Tables 4-7, supp. Tables 2-5): one agent variant
per row (``python -m benchmark list``), SR and SPL, the claims each table makes.

Registered through ``benchmark/report/table_defs.py``'s ``TABLES``.
"""

from __future__ import annotations

from benchmark.report.model import Claim, Row, TableDef

_NAV = "imagenav"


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
        budget="ablation",  # paper sec. 4.3: "all variants in the ablation study ... 50M steps"
    )


FILM_MAPPING = _ablation(
    "film_mapping",
    "Table 4: how the goal's activations become FiLM parameters",
    "film_mapping.csv",
    [
        ("no mapping (late fusion)", "N/A", "baseline"),
        ("semantic mapping", "Semantic Mapping", "mf:semantic"),
        ("fine-grained (FG/HR) mapping", "FG/HR Mapping", "mf"),
    ],
    [
        (
            "fine-grained mapping beats semantic mapping",
            "fine-grained (FG/HR) mapping",
            "semantic mapping",
        ),
        ("semantic mapping beats no mapping", "semantic mapping", "no mapping (late fusion)"),
    ],
)

MF_DEPTH = _ablation(
    "mf_depth",
    "Table 5: how many ResNet stages FiLM modulates",
    "mf_depth.csv",
    [
        ("FiLM on stage 1", "1", "mf"),
        ("FiLM on stages 1-2", "2", "mf:depth2"),
        ("FiLM on all 4 stages", "4", "mf:depth4"),
    ],
    [
        ("FiLM on stage 1 beats all 4 stages", "FiLM on stage 1", "FiLM on all 4 stages"),
        ("FiLM on stages 1-2 beats all 4 stages", "FiLM on stages 1-2", "FiLM on all 4 stages"),
    ],
)

EARLY_FUSION = _ablation(
    "early_fusion",
    "Table 6: how early fusion joins goal and observation",
    "early_fusion.csv",
    [
        ("3D stack", "3D stack", "ef:stack3d"),
        ("edge concat", "Edge concat", "ef:edge"),
        ("channel concat (FGPrompt-EF)", "Channel concat", "ef"),
    ],
    [
        ("channel concat beats edge concat", "channel concat (FGPrompt-EF)", "edge concat"),
        ("edge concat beats the 3D stack", "edge concat", "3D stack"),
    ],
)

JOINT_MODELING = _ablation(
    "joint_modeling",
    "Table 7: separate, tied and joint modelling of goal and observation",
    "joint_modeling.csv",
    [
        ("separate encoders (late fusion)", "Separate modeling", "baseline"),
        ("tied encoder", "Tied modeling", "tied"),
        ("joint modelling (FGPrompt-EF)", "Joint modeling", "ef"),
    ],
    [
        ("joint modelling beats the tied encoder", "joint modelling (FGPrompt-EF)", "tied encoder"),
        (
            "joint modelling beats separate encoders",
            "joint modelling (FGPrompt-EF)",
            "separate encoders (late fusion)",
        ),
    ],
)

SUPP_SF_REPRESENTATION = _ablation(
    "supp_sf_representation",
    "Supp. Table 2: how skip fusion represents its matches",
    "supp_sf_representation.csv",
    [
        ("match positions", "Position", "sf"),
        ("match descriptors", "Descriptors", "sf:descriptors"),
        ("descriptors and positions", "Descriptors + Position", "sf:both"),
    ],
    [
        ("positions beat descriptors", "match positions", "match descriptors"),
        (
            "positions beat descriptors and positions",
            "match positions",
            "descriptors and positions",
        ),
    ],
)

SUPP_FUSION_LAYER = _ablation(
    "supp_fusion_layer",
    "Supp. Table 3: which single stage FiLM modulates",
    "supp_fusion_layer.csv",
    [
        ("FiLM at stage 1", "1", "mf"),
        ("FiLM at stage 2", "2", "mf:layer2"),
        ("FiLM at stage 3", "3", "mf:layer3"),
        ("FiLM at stage 4", "4", "mf:layer4"),
    ],
    [(f"stage 1 beats stage {k}", "FiLM at stage 1", f"FiLM at stage {k}") for k in (2, 3, 4)],
)

SUPP_MAPPING_METHODS = _ablation(
    "supp_mapping_methods",
    "Supp. Table 4: semantic mapping variants against FG/HR mapping",
    "supp_mapping_methods.csv",
    [
        ("FG/HR mapping", "FG/HR", "mf"),
        ("semantic, each layer", "Semantic (each layer)", "mf:semantic"),
        ("semantic, last layer", "Semantic (last layer)", "mf:semantic-last"),
    ],
    [
        ("FG/HR beats semantic mapping of each layer", "FG/HR mapping", "semantic, each layer"),
        ("FG/HR beats semantic mapping of the last layer", "FG/HR mapping", "semantic, last layer"),
    ],
)

SUPP_FILM_VS_ATTENTION = _ablation(
    "supp_film_vs_attention",
    "Supp. Table 5: FiLM against self-attention as the mid fusion",
    "supp_film_vs_attention.csv",
    [("self-attention", "Self-attention", "mf:attention"), ("FiLM (FGPrompt-MF)", "Ours", "mf")],
    [("FiLM beats self-attention", "FiLM (FGPrompt-MF)", "self-attention")],
)
