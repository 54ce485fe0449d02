"""Re-analyse the reference study's published tables: Table 4 from Table 3, Table 5's path from Table 4,
Table 7 / Eq. (8) / Eq. (9) from Table 6, and the setting for the measured angle; say where the published
numbers agree with the data.

    python scripts/reanalyse_study_tables.py [--out report.md]

No simulation: it takes about a second on a CPU, so this is also its tiny mode.
"""

from __future__ import annotations

import argparse
import sys

from calibration.reanalysis import reanalyse, report_markdown


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None, help="also write the markdown report here")
    args = ap.parse_args(argv)
    text = report_markdown(reanalyse())
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
