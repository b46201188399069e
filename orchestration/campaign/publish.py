"""Publish a finished campaign as documentation results.

``python -m orchestration.campaign.publish SRC DEST --spec NAME [--step S] [--n N]``
writes into DEST (a folder of the repository, e.g. ``docs/results/campaign-single-rotor/
10ms``) the campaign's report (``report.html``, ``report.md``, figures,
``disagreements.csv``), its table ``cases.parquet``, and the case files that the report
lists (worst cases, disagreements), so that every re-run command printed in the report
works from the repository root. SRC is the campaign folder ``uavcosim campaign --out SRC``
wrote; the spec (name and overrides, as given to ``uavcosim campaign``) must be the one
that made it (checked against ``SRC/campaign.json``).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path
from typing import Any

from ..errors import UavCosimError
from ..util import to_jsonable
from .api import spec_info
from .cases import make_cases
from .defaults import CASES_DIR
from .defaults import TABLE_FILE as TABLE
from .errors import CampaignError
from .report import write_report
from .spec import CampaignSpec, load_spec

_CASE_LINK = re.compile(re.escape(CASES_DIR) + r"/(c\d+)\.toml")


def listed_cases(report_md: str) -> list[str]:
    """The case ids whose scenario files a report's text names, in order, once each."""
    return list(dict.fromkeys(_CASE_LINK.findall(report_md)))


def publish(spec: CampaignSpec, src: Path, dest: Path) -> dict[str, Any]:
    """Write the report of the campaign in ``src`` into ``dest`` (module doc).

    Returns
    -------
    dict
        ``report`` (path of ``report.html``), ``cases`` (ids of the case files copied) and
        ``table`` (path of the copied ``cases.parquet``).

    Raises
    ------
    CampaignError
        ``src`` holds no finished campaign, or another spec's.
    """
    import pandas as pd

    src, dest = Path(src), Path(dest)
    meta_path, table_path = src / "campaign.json", src / TABLE
    if not meta_path.is_file() or not table_path.is_file():
        raise CampaignError(f"{src}: no finished campaign (campaign.json and {TABLE} needed)")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    now, was = to_jsonable(spec.cases_key()), meta.get("cases", {})
    differ = sorted(k for k in set(now) | set(was) if now.get(k) != was.get(k))
    if differ:
        raise CampaignError(
            f"{src}: made by another spec than {spec.name!r} as given (differs in "
            f"{', '.join(differ)})"
        )
    table = pd.read_parquet(table_path)
    cases = make_cases(spec)
    dest.mkdir(parents=True, exist_ok=True)
    report = write_report(table, dest, spec_info(spec, dest, cases))
    ids = listed_cases((dest / "report.md").read_text(encoding="utf-8"))
    (dest / CASES_DIR).mkdir(exist_ok=True)
    for old in (dest / CASES_DIR).glob("*.toml"):
        old.unlink()
    for case_id in ids:
        shutil.copyfile(src / CASES_DIR / f"{case_id}.toml", dest / CASES_DIR / f"{case_id}.toml")
    shutil.copyfile(table_path, dest / TABLE)
    return {"report": report, "cases": ids, "table": dest / TABLE}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", help="the campaign folder (uavcosim campaign --out)")
    ap.add_argument("dest", help="where the report goes (e.g. docs/results/...)")
    ap.add_argument("--spec", required=True, help="the spec the campaign was run with")
    ap.add_argument("--step", type=float, help="the --step override, if one was given")
    ap.add_argument("--n", type=int, help="the --n override, if one was given")
    ap.add_argument("--seed", type=int, help="the --seed override, if one was given")
    args = ap.parse_args(argv)
    try:
        spec = load_spec(args.spec, {"step": args.step, "n": args.n, "seed": args.seed})
        done = publish(spec, Path(args.src), Path(args.dest))
    except UavCosimError as e:
        sys.stderr.write(f"publish: error: {e}\n")
        return 2
    print(f"report: {done['report']} ({len(done['cases'])} case files)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
