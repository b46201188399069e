"""The one home of the campaign defaults, names and bounds (spec, engine, store)."""

from __future__ import annotations

from pathlib import Path

from ..registry import CONTROLLERS

# -- the spec ------------------------------------------------------------------------------
SPECS_DIR = Path(__file__).resolve().parent / "specs"  # built-in specs, ``<name>.toml``
SAMPLERS = ("grid", "monte-carlo", "lhs")
DEFAULT_SAMPLER = "monte-carlo"
DEFAULT_N = 100  # cases of a Monte Carlo or Latin hypercube campaign
DEFAULT_SEED = 0
DEFAULT_CONTROLLERS = tuple(CONTROLLERS)  # every project controller
DEFAULT_BASE_SCENARIO = "nominal"  # Table 3 references, no event
DEFAULT_REPLACE_FAULTS = True
DEFAULT_TIMESERIES_INTERVAL = 0.01  # [s] spacing of the rows kept by --keep-timeseries

LOE_MAX = 0.9  # largest loss of effectiveness a campaign samples [-]
DEFAULT_GUST_DIRECTION = 0.0  # [rad] from +x towards +y: a gust along +x
ROTOR_CLASSES = {  # rotor layout of eq. (3): 1 and 3 on the roll axis, 2 and 4 on pitch
    "single": ((1,), (2,), (3,), (4,)),
    "adjacent": ((1, 2), (2, 3), (3, 4), (1, 4)),
    "opposite": ((1, 3), (2, 4)),
}

# -- the engine ----------------------------------------------------------------------------
# a worker process grows with every flight (pythonfmu 0.7 leaks; benchmarks/bench_campaign.py
# measured 0.16 to 0.4 MB per case): it is replaced by a fresh one after this many cases
DEFAULT_RECYCLE_AFTER = 100
WORKER_SATURATION = 1.0  # tasks a LocalCluster worker holds per thread (none waits behind)
IN_FLIGHT_PER_THREAD = 4  # tasks submitted ahead of the workers, per worker thread
MIN_IN_FLIGHT = 16
REFRESH = 1.0  # [s] the progress bar's refresh while no case ends
CONNECT_TIMEOUT = 30.0  # [s] to reach a --scheduler
WORKER_WAIT = 120.0  # [s] for an external cluster to offer its first worker
RELEASE_WAIT = 30.0  # [s] a recycled worker waits for its last result to be fetched
LOST_WORKER_TIMEOUT = "15 minutes"  # a LocalCluster keeps a Nanny whose worker restarts

# -- the results folder --------------------------------------------------------------------
CASES_DIR = "cases"  # one scenario file per case: cases/<case_id>.toml
TABLE_FILE = "cases.parquet"
JOURNAL_DIR = "journal"  # one small Parquet file per finished (case, controller)
TIMESERIES_DIR = "timeseries"
LOGS_DIR = "logs"  # what the LocalCluster workers print
CAMPAIGN_FILE = "campaign.json"  # the resolved spec, the FMU hashes and the versions
