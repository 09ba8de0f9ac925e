"""The numbers quoted in the prose of docs/*.md, held to the generated tables: a number written
with two decimals or more outside a ``regen`` block must appear in some block of the pages (or in
the generated pages ``paper_steps-*.md``), or be listed below with what it is. ``docs/regen.py
--check`` reports every other one, so a table regenerated with new figures cannot leave an old
figure standing in the text around it.

Where the check looks: whole pages, or the part of a page between two headings; the sections of
machine measurements (speed, real-time flights) and the design's constants are outside it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

MARK = re.compile(r"<!-- regen [\w.-]+ -->\n(?P<body>.*?)<!-- /regen -->", re.S)
NUMBER = re.compile(r"(?<![\w.])-?\d+\.\d{2,}(?![\w.])")
FENCE = re.compile(r"```.*?```", re.S)

#: page: (first heading, heading after the part) of each part checked; None: the whole page
SCOPES: Mapping[str, tuple[tuple[str | None, str | None], ...]] = {
    "campaigns.md": (("## Settling: claim (a)", None),),
    "tuning.md": ((None, None),),
    "results.md": ((None, "## Speed"),),
    "design.md": (("## 14.", "## 16."),),
}

#: numbers the checked prose may hold without a table: {page: {number: what it is}}
NOT_RESULTS: Mapping[str, Mapping[str, str]] = {
    "campaigns.md": {
        "4.70": "Lemma 1's bound of step (3.3) with Table 1's gains (analytic)",
        "0.18": "a step size of the campaign (an input)",
        "1.49": "a ratio an earlier version of the page claimed (quoted as wrong)",
        "0.36": "the lag under which a first version of the campaign diverged (history)",
        "0.01": "a tolerance",
        "2.83": "ESOBC's 5 Hz cell of campaigns.frequency_force in mm",
        "2.92": "BC's 5 Hz cell of campaigns.frequency_force in mm",
    },
    "tuning.md": {
        "0.578": "the first protocol's figure (history, labelled)",
        "0.353": "the first protocol's figure (history, labelled)",
        "0.95": "the bound of FTBC's exponent (an input)",
        "0.005": "a noise level or a bound (an input)",
        "0.0613": "the first protocol's figure (history, labelled)",
        "0.0809": "the first protocol's figure (history, labelled)",
        "0.0759": "the first protocol's figure (history, labelled)",
        "0.112": "the first protocol's figure (history, labelled)",
        "0.0811": "the first protocol's figure (history, labelled)",
        "0.230": "the first protocol's figure (history, labelled)",
        "0.0835": "the first protocol's figure (history, labelled)",
        "0.212": "the first protocol's figure (history, labelled)",
        "0.038": "the first protocol's figure (history, labelled)",
        "0.096": "the first protocol's figure (history, labelled)",
        "0.014": "the first protocol's figure (history, labelled)",
        "0.049": "the first protocol's figure (history, labelled)",
        "0.017": "the first protocol's figure (history, labelled)",
        "0.116": "the first protocol's figure (history, labelled)",
        "0.012": "the first protocol's figure (history, labelled)",
        "0.160": "the first protocol's figure (history, labelled)",
        "0.0044": "the first protocol's figure (history, labelled)",
        "0.0133": "the first protocol's figure (history, labelled)",
    },
    "results.md": {},
    "design.md": {
        "2.14": "the (4.1) force per unit mass (an input)",
        "5.83": "the bound T_ob with Table 1's gains (analytic)",
        "0.0022": "the printed L2 (analytic)",
        "0.8654": "the corrected L2 (analytic)",
        "0.3537": "the corrected r1 (analytic)",
        "10.42": "the printed r1 (analytic)",
        "2.236": "the literal ESO's poles (analytic)",
        "0.176": "the yaw torque at hover thrust (analytic)",
        "11.92": "the airframe's maximum thrust (analytic)",
        "0.05": "the linear zone delta (an input)",
    },
}
_EQUATION = re.compile(r"^[2-4]\.\d{2}$")  # the paper's equation numbers, (3.41)


def _part(text: str, first: str | None, after: str | None) -> str:
    start = text.index(first) if first else 0
    end = text.index(after, start) if after else len(text)
    return text[start:end]


def unquoted(docs: Path) -> list[str]:
    """``page: number`` for each number of the checked prose found in no generated table and not
    listed in :data:`NOT_RESULTS`."""
    pages = {p.name: p.read_text() for p in sorted(docs.glob("*.md"))}
    tables = " ".join(m["body"] for t in pages.values() for m in MARK.finditer(t))
    tables += " ".join(t for n, t in pages.items() if n.startswith("paper_steps-"))
    quoted = set(NUMBER.findall(tables))
    out = []
    for name, parts in SCOPES.items():
        allowed = NOT_RESULTS.get(name, {})
        for first, after in parts:
            prose = FENCE.sub("", MARK.sub("", _part(pages[name], first, after)))
            for n in dict.fromkeys(NUMBER.findall(prose)):
                if n not in quoted and n not in allowed and not _EQUATION.match(n):
                    out.append(f"{name}: {n}")
    return out
