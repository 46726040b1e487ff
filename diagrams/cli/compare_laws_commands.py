"""`ibvs-sim compare-laws`: IBVS, PBVS and 2 1/2-D on the classic cases
(diagrams.studies.compare_laws), and IBVS on the target's lines or image (``--features``).

Prints one row per run (status, iterations, retreat, path deviation, whether the target stayed
in view) and writes `comparison.json` and the figures into `--out`. Exit status: 0 when every
run ran (whatever its status), 1 when one failed with an error, 2 on bad input.
"""

from __future__ import annotations

from diagrams.cli.main import add_command
from diagrams.cli.run_commands import add_study_folder_options, study_folder
from diagrams.studies.compare_laws import (FEATURES, case_names, compare_laws, summary_rows,
                                   write_comparison)
from diagrams.outputs.summary import number
from ibvs.ibvs_law import LAWS


def add_commands(subparsers) -> None:
    command = add_command(subparsers, "compare-laws")
    command.add_argument("--case", action="append", choices=case_names(),
                         help="a case to run (repeatable; default all)")
    command.add_argument("--law", action="append", choices=list(LAWS),
                         help="a law to run (repeatable; default all, or none with --features)")
    command.add_argument("--features", action="append", choices=list(FEATURES),
                         help="IBVS on the target's lines or on its image, beside the laws "
                              "(repeatable)")
    add_study_folder_options(command, "compare-laws", "the comparison")
    command.set_defaults(run=run_comparison)


def run_comparison(args) -> int:
    laws = tuple(args.law or (() if args.features else LAWS))
    with study_folder(args, "compare-laws", "files", bool) as out:
        results = compare_laws(args.case, laws, tuple(args.features or ()))
        paths = write_comparison(results, out)
    print(f"{'case':<14}{'law':<12}{'status':<11}{'iterations':>10}{'retreat':>9}"
          f"{'off line (m)':>13}  target in view  reference in view")
    rows = summary_rows(results)
    for row in rows:
        iterations = "-" if row["iterations"] is None else str(row["iterations"])
        print(f"{row['case']:<14}{row['law']:<12}{row['status']:<11}{iterations:>10}"
              f"{number(row['retreat'], '>9.3g')}{number(row['line_deviation_m'], '>13.3g')}  "
              f"{yes_no(row['target_stayed_in_view']):<15} "
              f"{yes_no(row['reference_stayed_in_view'])}")
    for path in paths:
        print(f"  wrote {path}")
    return 1 if any(row["status"] == "error" for row in rows) else 0


def yes_no(value: bool | None) -> str:
    return "-" if value is None else "yes" if value else "no"
