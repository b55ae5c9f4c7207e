"""The paper's tables that this suite regenerates, and the claims each one tests.

Row labels of the paper's side match ``method`` in ``results/paper/<file>.csv``
(transcribed from the paper). Add a table here and ``benchmark tables`` builds it.
"""

from __future__ import annotations

from benchmark.tables import Claim, Row, TableDef

FUSION = TableDef(
    name="fusion",
    title="Goal-prompting methods on ImageNav (paper: Gibson; ours: procedural houses/val)",
    paper_file="fusion.csv",
    rows=(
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
    ),
)

TABLES = (FUSION,)
