"""Regenerate the README's generated sections from the code and from real runs.

Run: python tools/update_readme.py        (rewrites README.md in place)
     python tools/update_readme.py --check (exit 1 if README.md is out of date)

Sections between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` are replaced:
``config-keys`` (``mjplan keys``) and ``nominal-table`` (the four thesis configs planned
now, beside the thesis's Tables 4.1, 4.2, 5.1, 5.2).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mjplan.config import load_config, reference_table  # noqa: E402
from mjplan.planner import build, plan  # noqa: E402

# Nominal cost and peak the thesis reports (READING-NOTES.md, "The numbers the text reports")
THESIS = {
    "rrrtt_unconstrained": ("RRRTT, q0' = 0", "Table 4.1", 199, 1382),
    "rrrtt_constrained": ("RRRTT, joint-limit penalty", "Table 4.2", 4314, 213565),
    "rrrrr_unconstrained": ("RRRRR, q0' = 0", "Table 5.1", 3631, 68685),
    "rrrrr_constrained": ("RRRRR, joint-limit penalty", "Table 5.2", 4010, 76217),
}


def nominal_table() -> str:
    """The nominal cost and peak of the thesis configs, beside the thesis."""
    rows = [
        "| run | thesis | thesis cost | mjplan cost | thesis peak | mjplan peak | windows |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, (label, table, cost, peak) in THESIS.items():
        result = plan(build(load_config(ROOT / "configs" / f"{name}.yaml")))
        c = result.nominal_cost
        rows.append(
            f"| `{name}` ({label}) | {table} | {cost} | {c.cost:.0f} | {peak} | {c.peak:.0f} "
            f"| {len(result.windows)} |"
        )
    return "\n".join(rows)


def render(text: str) -> str:
    """Replace every generated section of the README text."""
    sections = {"config-keys": reference_table(), "nominal-table": nominal_table()}
    for name, body in sections.items():
        pattern = re.compile(rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"README.md has no section {name!r}")
        text = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


def main() -> int:
    """Rewrite or check README.md."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--check", action="store_true")
    args = parser.parse_args()
    readme = ROOT / "README.md"
    old = readme.read_text()
    new = render(old)
    if args.check:
        if new != old:
            sys.stderr.write("README.md is out of date: run python tools/update_readme.py\n")
            return 1
        return 0
    readme.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
