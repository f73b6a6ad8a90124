"""Load every robot of the example-robot-data wheel and print what happened.

Run: python tools/sweep_robots.py              (one case per distinct chain to a leaf)
     python tools/sweep_robots.py --every-leaf (a case per leaf link)
     python tools/sweep_robots.py --markdown   (both, as the README's Robots section shows;
                                                tools/update_readme.py writes it there)

The cases, the expected refusals and the comparison with Pinocchio are those of
``tests/test_robot_sweep.py`` (``tests/robot_sweep.py``). Exit status 1 when a case is
refused for a reason the test does not expect, or differs from Pinocchio by more than its
tolerance; any exception other than ``MjplanError`` propagates.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "tests"))

import robot_sweep  # noqa: E402


def sweep(every_leaf: bool = False) -> list[robot_sweep.Outcome]:
    """Run every case."""
    return [robot_sweep.run_case(case) for case in robot_sweep.cases(every_leaf)]


def table(columns: dict[str, list[robot_sweep.Outcome]]) -> str:
    """The counts as a Markdown table: loaded, then refused by reason; one column per sweep."""
    rows: list[list[str]] = [["loaded and matching Pinocchio"], ["of which with continuous joints"]]
    rows += [[f"refused: {reason}"] for reason in robot_sweep.REASONS]
    unexpected = sorted(
        {o.reason for os in columns.values() for o in os if o.reason is not None}
        - set(robot_sweep.REASONS)
    )
    rows += [[f"refused, **unexpected**: {reason}"] for reason in unexpected]
    rows += [["all cases"], ["worst relative error of value, J, J' against Pinocchio"]]
    for outcomes in columns.values():
        loaded = [o for o in outcomes if o.reason is None]
        refused = Counter(o.reason for o in outcomes if o.reason is not None)
        worst = [max((o.errors[k] for o in loaded), default=0.0) for k in ("value", "J", "J'")]
        counts = [len(loaded), sum(1 for o in loaded if o.continuous)]
        counts += [refused[r] for r in (*robot_sweep.REASONS, *unexpected)] + [len(outcomes)]
        for row, count in zip(rows, counts, strict=False):
            row.append(str(count))
        rows[-1].append(", ".join(f"{e:.1e}" for e in worst))
    head = ["outcome", *columns]
    lines = ["| " + " | ".join(head) + " |", "|---" + "|---:" * len(columns) + "|"]
    return "\n".join([*lines, *("| " + " | ".join(r) + " |" for r in rows)])


def readme_table() -> str:
    """Both sweeps, as the README's Robots section shows them."""
    files = len(robot_sweep.urdf_files())
    return table(
        {
            f"each distinct chain to a leaf ({files} URDF files)": sweep(),
            "every leaf link": sweep(every_leaf=True),
        }
    )


def main() -> int:
    """Print the counts; exit 1 on an unexpected refusal or a mismatch."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--every-leaf", action="store_true", help="a case per leaf link")
    parser.add_argument("--markdown", action="store_true", help="print the README's table")
    args = parser.parse_args()
    if args.markdown:
        print(readme_table())
        return 0
    t0 = time.perf_counter()
    outcomes = sweep(args.every_leaf)
    elapsed = time.perf_counter() - t0
    print(table({"cases": outcomes}))
    print(f"\n{len(outcomes)} cases in {elapsed:.1f} s")
    bad = [o for o in outcomes if (o.reason or "").startswith("unexpected")] + [
        o for o in outcomes if o.reason is None and max(o.errors.values()) > robot_sweep.TOL
    ]
    for o in bad:
        print(f"FAILED {o.case.label}: {o.reason or o.errors}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
