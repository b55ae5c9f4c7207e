"""The learned agents' variants, in one table: name -> (description, fusion arguments).

Pure data (no torch), so that the registry (``baselines/__init__.py``) lists the variants
without building anything and ``baselines/agents.py`` builds them from the same table.
Each variant is a fixed set of fusion-block arguments taken from the paper's tables.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any, NamedTuple


class Variant(NamedTuple):
    description: str
    kwargs: dict[str, Any]


_ALL = (0, 1, 2, 3)
_FGHR = "fghr"


def _table(rows: dict[str, tuple[str, dict[str, Any]]]) -> MappingProxyType[str, Variant]:
    return MappingProxyType({name: Variant(*row) for name, row in rows.items()})


# fmt: off
VARIANTS: MappingProxyType[str, MappingProxyType[str, Variant]] = MappingProxyType(
    {
        # Tables "Comparison of goal prompting methods", "Does joint modeling work?".
        "baseline": _table(
            {
                "default": ("ResNet9 (paper)", {"backbone": "resnet9"}),
                "r18": ("ResNet18", {"backbone": "resnet18"}),
                "r50": ("ResNet50", {"backbone": "resnet50"}),
            }
        ),
        "tied": _table({"default": ("as in the paper", {"backbone": "resnet9", "tied": True})}),
        # Table "How to perform early fusion?"; EF-R50 is the released 94.2% SR checkpoint.
        "ef": _table(
            {
                "default": ("channel concat, ResNet9 (paper)",
                            {"mode": "channel", "backbone": "resnet9"}),
                "edge": ("edge concat (side by side)", {"mode": "edge", "backbone": "resnet9"}),
                "stack3d": ("3D stack: a depth axis and 3D convolutions",
                            {"mode": "stack3d", "backbone": "resnet9"}),
                "r18": ("channel concat, ResNet18", {"mode": "channel", "backbone": "resnet18"}),
                "r50": ("channel concat, ResNet50", {"mode": "channel", "backbone": "resnet50"}),
            }
        ),
        # Tables "How to map activation into affine factors?", "How deep should the Mid
        # Fusion perform?", supp. Tables 3 (fusion layer), 4 (semantic), 5 (attention).
        # The paper's MF ("Ours" in its MF tables, 77.3 SR = depth 1 = layer 1) fuses the
        # first stage; the released config's film_layers [0,1,2,3] is depth4.
        "mf": _table(
            {
                "default": ("fine-grained/high-res. FiLM (1x1 convs) on stage 1 (paper's MF)",
                            {"layers": (0,), "mapping": _FGHR}),
                "depth1": ("FiLM on the first stage only (= default)",
                           {"layers": (0,), "mapping": _FGHR}),
                "depth2": ("FiLM on the first 2 stages", {"layers": (0, 1), "mapping": _FGHR}),
                "depth4": ("FiLM on all 4 stages (the released code's film_layers)",
                           {"layers": _ALL, "mapping": _FGHR}),
                "layer1": ("a single FiLM layer at stage 1", {"layers": (0,), "mapping": _FGHR}),
                "layer2": ("a single FiLM layer at stage 2", {"layers": (1,), "mapping": _FGHR}),
                "layer3": ("a single FiLM layer at stage 3", {"layers": (2,), "mapping": _FGHR}),
                "layer4": ("a single FiLM layer at stage 4", {"layers": (3,), "mapping": _FGHR}),
                "semantic": ("semantic mapping: pooled goal activations per stage",
                             {"layers": _ALL, "mapping": "semantic"}),
                "semantic-last": ("semantic mapping from the last-layer goal embedding",
                                  {"layers": _ALL, "mapping": "semantic-last"}),
                # supp. D: queries from "the first layer of the goal encoder".
                "attention": ("self-attention in place of FiLM (supp. D)",
                              {"layers": (0,), "mapping": "attention"}),
            }
        ),
        # Table "Comparison of goal prompting methods" and supp. Table 2.
        "sf": _table(
            {
                "default": ("match positions (x0,y0,x1,y1), OpenCV SIFT",
                            {"representation": "position", "matcher": "opencv"}),
                "descriptors": ("matched descriptors",
                                {"representation": "descriptors", "matcher": "opencv"}),
                "both": ("positions and descriptors",
                         {"representation": "both", "matcher": "opencv"}),
                "torch": ("match positions, batched torch (kornia) SIFT",
                          {"representation": "position", "matcher": "torch"}),
            }
        ),
    }
)
# fmt: on


def descriptions(family: str) -> MappingProxyType[str, str]:
    """Variant name -> one-line description, for the registry."""
    return MappingProxyType({name: v.description for name, v in VARIANTS[family].items()})
